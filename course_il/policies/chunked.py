"""Action chunks: observation history in, a chunk of future actions out, executed with a receding horizon.

Diffusion Policy (Chi et al., 2023) predicts, from the last ``obs_horizon``
observations, the next ``pred_horizon`` actions, executes the first
``action_horizon`` of them open loop and then predicts again. This module holds
the two pieces any head needs for that, independent of the head:

* :func:`chunk_dataset`: the training pairs of a demonstration dataset, one per
  time step ``t`` of every episode: the observations ``t - obs_horizon + 1 .. t``
  flattened (the first observation repeated before the episode's start) and the
  actions ``t .. t + pred_horizon - 1`` flattened (the last action repeated past
  its end), as Diffusion Policy pads them;
* :class:`ChunkedAgent`: the receding-horizon executor for the kit's batched
  evaluation (``wants_episode_ids = True``): per episode an observation history
  and a queue of actions; the policy is called, for all episodes whose queue is
  empty at once, on the stacked histories, and the first ``action_horizon``
  actions of each chunk are queued.

A head is any ``nn.Module`` mapping (B, obs_horizon * O) to (B, pred_horizon * D),
through ``act(x, generator=..., **kw)`` (a diffusion policy) or ``forward`` (an MSE
network): :class:`course_il.policies.diffusion.DiffusionPolicy` works unchanged,
with ``act_dim = pred_horizon * D``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn


class ChunkDataset:
    """Training pairs of chunks: ``tensors()`` -> (obs (N, To * O), act (N, Tp * D)), float32."""

    def __init__(self, obs: torch.Tensor, act: torch.Tensor, obs_horizon: int, pred_horizon: int) -> None:
        self.obs, self.act = obs, act
        self.obs_horizon, self.pred_horizon = int(obs_horizon), int(pred_horizon)

    def tensors(self) -> tuple[torch.Tensor, torch.Tensor]:
        return self.obs, self.act

    def __len__(self) -> int:
        return len(self.obs)


def _check_horizons(**horizons: int) -> None:
    for name, value in horizons.items():
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")


def chunk_dataset(demos: Any, obs_horizon: int = 2, pred_horizon: int = 16) -> ChunkDataset:
    """The chunk pairs of ``demos`` (a :class:`course_il.data.Dataset`, or a list of (obs (T, O), act (T, D)))."""
    _check_horizons(obs_horizon=obs_horizon, pred_horizon=pred_horizon)
    if hasattr(demos, "episode_starts"):
        obs, act = np.asarray(demos.obs, dtype=np.float32), np.asarray(demos.act, dtype=np.float32)
        starts, lengths = np.asarray(demos.episode_starts), np.asarray(demos.episode_lengths)
        episodes = [(obs[s:s + n], act[s:s + n]) for s, n in zip(starts, lengths)]
    else:
        episodes = [(np.asarray(o, dtype=np.float32), np.asarray(a, dtype=np.float32)) for o, a in demos]
    xs, ys = [], []
    for o, a in episodes:
        n = len(a)
        if n == 0:
            continue
        a = a.reshape(n, -1)
        t = np.arange(n)
        oi = np.clip(t[:, None] - np.arange(obs_horizon - 1, -1, -1)[None, :], 0, n - 1)  # (n, To), oldest first
        ai = np.clip(t[:, None] + np.arange(pred_horizon)[None, :], 0, n - 1)  # (n, Tp)
        xs.append(o[oi].reshape(n, -1))
        ys.append(a[ai].reshape(n, -1))
    if not xs:
        raise ValueError("chunk_dataset: the demonstrations hold no steps")
    return ChunkDataset(torch.from_numpy(np.concatenate(xs)), torch.from_numpy(np.concatenate(ys)),
                        obs_horizon, pred_horizon)


class ChunkedAgent:
    """Receding-horizon executor of a chunk policy, for :func:`course_il.evaluate.evaluate` (batched).

    Args:
        policy: maps (B, obs_horizon * O) to (B, pred_horizon * act_dim), by ``act(x, generator=..., **act_kwargs)``
            if it has one, else by calling it (its output is then clipped to [-1, 1]).
        obs_horizon, pred_horizon, action_horizon: To, Tp and Ta (Ta <= Tp): each chunk's first Ta actions run.
        seed: seeds the agent's generator (re-seeded by ``reset(seed)``).
    """

    wants_episode_ids = True

    def __init__(self, policy: nn.Module, obs_horizon: int = 2, pred_horizon: int = 16, action_horizon: int = 8,
                 seed: int = 0, name: str | None = None, **act_kwargs: Any) -> None:
        _check_horizons(obs_horizon=obs_horizon, pred_horizon=pred_horizon, action_horizon=action_horizon)
        if action_horizon > pred_horizon:
            raise ValueError(f"action_horizon ({action_horizon}) must be at most pred_horizon ({pred_horizon})")
        self.policy = policy
        self.obs_horizon, self.pred_horizon, self.action_horizon = int(obs_horizon), int(pred_horizon), int(action_horizon)
        self.act_kwargs = act_kwargs
        self.name = name
        self.generator = torch.Generator().manual_seed(int(seed))
        self._stochastic = callable(getattr(policy, "act", None))
        self._history: dict[int, list[np.ndarray]] = {}
        self._queue: dict[int, list[np.ndarray]] = {}
        self.n_policy_calls = 0

    def __repr__(self) -> str:
        return self.name or f"ChunkedAgent({type(self.policy).__name__}, To={self.obs_horizon}, " \
                            f"Tp={self.pred_horizon}, Ta={self.action_horizon})"

    def reset(self, seed: int | None = None) -> None:
        """Forget every episode's history and queue; re-seed the generator."""
        self._history.clear()
        self._queue.clear()
        if seed is not None:
            self.generator.manual_seed(int(seed))

    @torch.no_grad()
    def _chunks(self, x: np.ndarray) -> np.ndarray:
        self.policy.eval()
        t = torch.as_tensor(x, dtype=torch.float32)
        if self._stochastic:
            out = self.policy.act(t, generator=self.generator, **self.act_kwargs)
        else:
            out = self.policy(t).clamp(-1.0, 1.0)
        self.n_policy_calls += 1
        return out.detach().numpy().astype(np.float32).reshape(len(x), self.pred_horizon, -1)

    def act_batch(self, obs: np.ndarray, episode_ids: Any = None) -> np.ndarray:
        """obs (B, O) of the live episodes ``episode_ids`` (default 0..B-1) -> actions (B, D)."""
        obs = np.asarray(obs, dtype=np.float32)
        ids = list(range(len(obs))) if episode_ids is None else [int(i) for i in episode_ids]
        if len(ids) != len(obs):
            raise ValueError(f"act_batch got {len(obs)} observations for {len(ids)} episode ids")
        for i, o in zip(ids, obs):
            hist = self._history.get(i)
            if hist is None:  # an episode's first step: its history is its first observation repeated
                self._history[i] = [o] * self.obs_horizon
                self._queue[i] = []
            else:
                hist.append(o)
                del hist[:-self.obs_horizon]
        need = [i for i in ids if not self._queue[i]]
        if need:
            x = np.stack([np.concatenate(self._history[i]) for i in need])
            for i, chunk in zip(need, self._chunks(x)):
                self._queue[i] = list(chunk[:self.action_horizon])
        return np.stack([self._queue[i].pop(0) for i in ids])

    def act(self, obs: np.ndarray) -> np.ndarray:
        """One episode at a time (episode id 0; call ``reset`` between episodes)."""
        return self.act_batch(np.asarray(obs, dtype=np.float32).reshape(1, -1), [0])[0]


__all__ = ["ChunkDataset", "ChunkedAgent", "chunk_dataset"]
