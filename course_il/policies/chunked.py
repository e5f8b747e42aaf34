"""Action chunks: observation history in, a chunk of future actions out, executed with a receding horizon.

Diffusion Policy (Chi et al., 2023) predicts, from the last ``obs_horizon``
observations (To), the next ``pred_horizon`` actions (Tp), executes the first
``action_horizon`` of them (Ta <= Tp) open loop and then predicts again. The two
pieces that say *how* are the exercises of notebook 07, handed in as plug-ins
(the reference solutions, or a student's)::

    ex = course_il.exercises.load("solutions/07_pusht.ipynb")
    data = chunk_dataset(demos, To, Tp, chunk_fn=ex.chunk_demos)         # training pairs
    agent = ChunkedAgent(policy, To, Tp, Ta, step_fn=ex.receding_horizon_step)

* ``chunk_demos(obs (N, O), act (N, D), episode_starts (E,), obs_horizon, pred_horizon)
  -> (obs_chunks (N, To * O), act_chunks (N, Tp * D))``: one training pair per
  step of every episode;
* ``receding_horizon_step(obs (B, O), history (B, To, O), plan (B, Tp, D), k (B,),
  chunk_fn, action_horizon) -> (action (B, D), history, plan, k)``: one step of
  the executor for a batch of episodes (``k`` = -1 marks an episode's first step).

This module holds only the plumbing around them: :class:`ChunkDataset` (what
``course_il.train.train_loop`` trains on) and :class:`ChunkedAgent`, the
executor for the kit's batched evaluation (``wants_episode_ids = True``), which
keeps each episode's history, plan and counter and stacks them for the live
episodes. A head is any ``nn.Module`` mapping (B, To * O) to (B, Tp * D), by
``act(x, generator=..., **kw)`` (a diffusion or mixture policy) or ``forward``
(an MSE network): :class:`course_il.policies.diffusion.DiffusionPolicy` works
unchanged with ``act_dim = Tp * D``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from course_il.policies.diffusion import DiffusionRecipe

ChunkFn = Callable[..., tuple[torch.Tensor, torch.Tensor]]
StepFn = Callable[..., tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]]


class ChunkDataset:
    """Training pairs of chunks: ``tensors()`` -> (obs (N, To * O), act (N, Tp * D)), float32."""

    def __init__(self, obs: torch.Tensor, act: torch.Tensor, obs_horizon: int, pred_horizon: int) -> None:
        self.obs, self.act = obs, act
        self.obs_horizon, self.pred_horizon = int(obs_horizon), int(pred_horizon)

    def tensors(self) -> tuple[torch.Tensor, torch.Tensor]:
        return self.obs, self.act

    def __len__(self) -> int:
        return len(self.obs)


def check_horizons(**horizons: int) -> None:
    """``ValueError`` naming the first horizon that is not an integer >= 1."""
    for name, value in horizons.items():
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")


def _episodes(demos: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(obs (N, O), act (N, D), episode_starts (E,)) of a Dataset or a list of (obs (T, O), act (T, D))."""
    if hasattr(demos, "episode_starts"):
        obs, act = np.asarray(demos.obs, dtype=np.float32), np.asarray(demos.act, dtype=np.float32)
        lengths = np.asarray(demos.episode_lengths())
        starts = np.asarray(demos.episode_starts())[lengths > 0]
    else:
        pairs = [(np.asarray(o, dtype=np.float32), np.asarray(a, dtype=np.float32)) for o, a in demos]
        pairs = [(o.reshape(len(o), -1), a.reshape(len(a), -1)) for o, a in pairs if len(a)]
        if not pairs:
            raise ValueError("chunk_dataset: the demonstrations hold no steps")
        starts = np.cumsum([0] + [len(a) for _, a in pairs[:-1]])
        obs, act = np.concatenate([o for o, _ in pairs]), np.concatenate([a for _, a in pairs])
    if len(act) == 0:
        raise ValueError("chunk_dataset: the demonstrations hold no steps")
    return obs, act.reshape(len(act), -1), starts.astype(np.int64)


def chunk_dataset(demos: Any, obs_horizon: int = 2, pred_horizon: int = 8, *, chunk_fn: ChunkFn) -> ChunkDataset:
    """The chunk pairs of ``demos`` (a :class:`course_il.data.Dataset`, or a list of (obs (T, O), act (T, D)))
    made by ``chunk_fn`` (notebook 07's ``chunk_demos``)."""
    check_horizons(obs_horizon=obs_horizon, pred_horizon=pred_horizon)
    obs, act, starts = _episodes(demos)
    x, y = chunk_fn(torch.from_numpy(obs), torch.from_numpy(act), torch.from_numpy(starts), int(obs_horizon),
                    int(pred_horizon))
    n, o, d = len(obs), obs.shape[1], act.shape[1]
    if tuple(x.shape) != (n, obs_horizon * o) or tuple(y.shape) != (n, pred_horizon * d):
        raise ValueError(f"chunk_fn returned shapes {tuple(x.shape)} and {tuple(y.shape)}; expected "
                         f"({n}, {obs_horizon * o}) and ({n}, {pred_horizon * d})")
    return ChunkDataset(x.float().contiguous(), y.float().contiguous(), obs_horizon, pred_horizon)


class ChunkedAgent:
    """Receding-horizon executor of a chunk policy, for :func:`course_il.evaluate.evaluate` (batched).

    Args:
        policy: maps (B, obs_horizon * O) to (B, pred_horizon * act_dim), by ``act(x, generator=..., **act_kwargs)``
            if it has one, else by calling it (its output is then clipped to [-1, 1]).
        obs_horizon, pred_horizon, action_horizon: To, Tp and Ta (Ta <= Tp): each chunk's first Ta actions run.
        step_fn: ``receding_horizon_step`` of notebook 07 (which actions run, when to plan again).
        act_dim: D, the size of one action (default: the policy's ``act_dim`` or ``out_dim`` over Tp).
        seed: seeds the agent's generator (re-seeded by ``reset(seed)``).

    ``n_policy_calls`` counts the batched calls of the policy and ``n_plans`` the chunks planned.
    """

    wants_episode_ids = True

    def __init__(self, policy: nn.Module, obs_horizon: int = 2, pred_horizon: int = 8, action_horizon: int = 4,
                 *, step_fn: StepFn, act_dim: int | None = None, seed: int = 0, name: str | None = None,
                 **act_kwargs: Any) -> None:
        check_horizons(obs_horizon=obs_horizon, pred_horizon=pred_horizon, action_horizon=action_horizon)
        if action_horizon > pred_horizon:
            raise ValueError(f"action_horizon ({action_horizon}) must be at most pred_horizon ({pred_horizon})")
        if not callable(step_fn):
            raise TypeError("ChunkedAgent needs step_fn=receding_horizon_step (notebook 07)")
        self.policy, self.step_fn = policy, step_fn
        if act_dim is None:
            size = getattr(policy, "act_dim", None) or getattr(policy, "out_dim", None)
            if size is None or int(size) % int(pred_horizon):
                raise ValueError("ChunkedAgent cannot tell the size of one action from the policy: pass act_dim")
            act_dim = int(size) // int(pred_horizon)
        self.act_dim = int(act_dim)
        self.obs_horizon, self.pred_horizon, self.action_horizon = int(obs_horizon), int(pred_horizon), int(action_horizon)
        self.act_kwargs = act_kwargs
        self.name = name
        self.generator = torch.Generator().manual_seed(int(seed))
        self._stochastic = callable(getattr(policy, "act", None))
        self._state: dict[int, tuple[torch.Tensor, torch.Tensor, int]] = {}  # episode -> (history, plan, k)
        self.n_policy_calls = 0
        self.n_plans = 0

    def __repr__(self) -> str:
        return self.name or f"ChunkedAgent({type(self.policy).__name__}, To={self.obs_horizon}, " \
                            f"Tp={self.pred_horizon}, Ta={self.action_horizon})"

    def reset(self, seed: int | None = None) -> None:
        """Forget every episode's history and plan; re-seed the generator."""
        self._state.clear()
        if seed is not None:
            self.generator.manual_seed(int(seed))

    @torch.no_grad()
    def chunks(self, x: torch.Tensor) -> torch.Tensor:
        """The policy on stacked histories: (n, To * O) -> (n, Tp * D) (the ``chunk_fn`` of ``step_fn``)."""
        self.policy.eval()
        x = torch.as_tensor(x, dtype=torch.float32)
        if self._stochastic:
            out = self.policy.act(x, generator=self.generator, **self.act_kwargs)
        else:
            out = self.policy(x).clamp(-1.0, 1.0)
        self.n_policy_calls += 1
        self.n_plans += len(x)
        return out.detach().float()

    @torch.no_grad()
    def act_batch(self, obs: np.ndarray, episode_ids: Any = None) -> np.ndarray:
        """obs (B, O) of the live episodes ``episode_ids`` (default 0..B-1) -> actions (B, D)."""
        obs_t = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        ids = list(range(len(obs_t))) if episode_ids is None else [int(i) for i in episode_ids]
        if len(ids) != len(obs_t):
            raise ValueError(f"act_batch got {len(obs_t)} observations for {len(ids)} episode ids")
        o = obs_t.shape[1]
        fresh = (torch.zeros(self.obs_horizon, o), torch.zeros(self.pred_horizon, self.act_dim), -1)  # k = -1: new
        states = [self._state.get(i, fresh) for i in ids]
        history = torch.stack([h for h, _, _ in states])  # (B, To, O)
        plan = torch.stack([p for _, p, _ in states])  # (B, Tp, D)
        k = torch.tensor([c for _, _, c in states], dtype=torch.long)  # (B,) actions of the plan already run
        action, history, plan, k = self.step_fn(obs_t, history, plan, k, self.chunks, self.action_horizon)
        for row, i in enumerate(ids):
            self._state[i] = (history[row].clone(), plan[row].clone(), int(k[row]))
        return torch.as_tensor(action).detach().numpy().astype(np.float32)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """One episode at a time (episode id 0; call ``reset`` between episodes)."""
        return self.act_batch(np.asarray(obs, dtype=np.float32).reshape(1, -1), [0])[0]


# ====================================================================== the recipe of notebook 07


@dataclass(frozen=True)
class PushTRecipe(DiffusionRecipe):
    """The budget of notebook 07 and ``course-il reproduce``'s PushT experiment: demonstrations of a mix
    of the expert's styles on keypoint observations, three heads (MSE, GMM, diffusion) with one action
    per step, and the diffusion head on action chunks. ``lr`` is the diffusion head's."""

    demos: str = "many"
    """the demonstrator mix (``PushTExpert.MIXES``: "many" is half cw, half ccw; "one" is the short way)"""
    obs_horizon: int = 2
    """To: observations the chunked head sees (the newest last)"""
    pred_horizon: int = 8
    """Tp: actions per predicted chunk"""
    action_horizon: int = 4
    """Ta: actions of each chunk executed before planning again"""
    mse_lr: float = 1e-3
    """Adam learning rate of the MSE head"""
    gmm_lr: float = 1e-3
    """Adam learning rate of the mixture head"""
    n_components: int = 5
    """mixture components K of the GMM head"""
    diffusion_hidden: int | None = None
    """width of the diffusion heads' eps-MLP (None: ``hidden``, the MSE and mixture heads' width)"""
    chunk_net: str = "unet"
    """the network of the diffusion and flow heads on chunks: "unet" (:class:`~course_il.policies.unet.ChunkUNet`,
    Diffusion Policy's 1-D temporal U-Net, trained with ``chunk_steps``, ``chunk_lr``, ``chunk_warmup`` and
    ``chunk_ema``) or "mlp" (the one-step heads' eps-MLP over the flattened chunk, with their budget)"""
    unet_channels: tuple[int, ...] = (32, 64)
    """the U-Net's features per level (Tp must be divisible by 2 ** (levels - 1))"""
    chunk_steps: int = 4000
    """Adam steps of a U-Net head"""
    chunk_lr: float = 2e-3
    """peak learning rate of a U-Net head (linear warm-up, then cosine decay to 0)"""
    chunk_warmup: int = 100
    """warm-up steps of a U-Net head"""
    chunk_ema: float | None = 0.999
    """decay of the moving average of a U-Net head's weights, which sampling uses (None: the last weights)"""
    chunk_components: tuple[int, ...] = (2, 5, 10)
    """the candidate K of the mixture on chunks ("GMM, chunks"): with several, each is trained on nine tenths
    of the demonstrations and the one of least negative log-likelihood on the held-out tenth is trained again
    on all of them; one is trained on all of them directly"""
    one_demo_heads: tuple[str, ...] = ()
    """heads trained a second time on the one-demonstrator mix ("one") for C3-PushT (the gap between diffusion
    and the mixture on chunks, one demonstrator against many); () skips it"""
    heads: tuple[str, ...] = ("MSE", "GMM", "diffusion", "diffusion, chunks")
    """the heads C8-PushT trains (``course_il.pusht_heads.HEADS``; the claim's own, "diffusion, chunks", always)"""
    first_seed_only: tuple[str, ...] = ()
    """heads trained on the first training seed only: measured beside the claim, not part of it"""

    POSITIVE_INTS = DiffusionRecipe.POSITIVE_INTS + ("obs_horizon", "pred_horizon", "action_horizon", "n_components",
                                                     "chunk_steps")
    HEADS = ("MSE", "GMM", "diffusion", "MSE, chunks", "GMM, chunks", "diffusion, chunks", "flow matching, chunks")
    CLAIM_HEAD = "diffusion, chunks"
    DECAYS = DiffusionRecipe.DECAYS + ("chunk_ema",)

    def _validate(self) -> None:
        super()._validate()
        from course_il.experts.pusht import PushTExpert

        if self.demos not in PushTExpert.MIXES:
            self._bad("demos", self.demos, f"one of {tuple(PushTExpert.MIXES)}")
        if self.action_horizon > self.pred_horizon:
            self._bad("action_horizon", self.action_horizon, f"at most pred_horizon = {self.pred_horizon}")
        for name in ("mse_lr", "gmm_lr", "chunk_lr"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 0:
                self._bad(name, v, "a finite number > 0")
        for name in ("heads", "first_seed_only", "one_demo_heads"):
            v = getattr(self, name)
            if not isinstance(v, tuple) or any(h not in self.HEADS for h in v):
                self._bad(name, v, f"a tuple of heads among {self.HEADS}")
        h = self.diffusion_hidden
        if h is not None and (isinstance(h, bool) or not isinstance(h, int) or h < 1):
            self._bad("diffusion_hidden", h, "None or an integer >= 1")
        if self.CLAIM_HEAD not in self.heads or self.CLAIM_HEAD in self.first_seed_only:
            self._bad("heads", self.heads, f"the claim's head {self.CLAIM_HEAD!r} on every seed")
        if self.chunk_net not in ("unet", "mlp"):
            self._bad("chunk_net", self.chunk_net, '"unet" or "mlp"')
        ch = self.unet_channels
        if not isinstance(ch, tuple) or not ch or any(isinstance(c, bool) or not isinstance(c, int) or c < 1 for c in ch):
            self._bad("unet_channels", ch, "a non-empty tuple of integers >= 1, e.g. (32, 64)")
        elif self.chunk_net == "unet" and self.pred_horizon % 2 ** (len(ch) - 1):
            self._bad("unet_channels", ch, f"at most {1 + int(np.log2(self.pred_horizon & -self.pred_horizon))} "
                                           f"levels for pred_horizon = {self.pred_horizon} (each level halves the chunk)")
        ks = self.chunk_components
        if not isinstance(ks, tuple) or not ks or any(isinstance(k, bool) or not isinstance(k, int) or k < 1 for k in ks):
            self._bad("chunk_components", ks, "a non-empty tuple of integers >= 1, e.g. (2, 5, 10)")
        w = self.chunk_warmup
        if isinstance(w, bool) or not isinstance(w, int) or not 0 <= w < self.chunk_steps:
            self._bad("chunk_warmup", w, f"an integer in [0, chunk_steps = {self.chunk_steps})")

    @property
    def chunk(self) -> tuple[int, int, int]:
        """(To, Tp, Ta)"""
        return self.obs_horizon, self.pred_horizon, self.action_horizon

    def describe(self) -> str:
        return (f"{self.n_demos} demos ('{self.demos}'), {self.n_steps} Adam steps (batch {self.batch_size}), "
                f"MLPs {self.depth}x{self.hidden}"
                + (f" (diffusion's eps-MLP {self.depth}x{self.diffusion_hidden})" if self.diffusion_hidden else "")
                + f", diffusion T = {self.T} / DDIM {self.ddim_steps} at eta {self.ddim_eta:g}, "
                f"chunks (To, Tp, Ta) = {self.chunk}"
                + (f" with a U-Net {'/'.join(map(str, self.unet_channels))} ({self.chunk_steps} steps, lr "
                   f"{self.chunk_lr:g}" + (f", EMA {self.chunk_ema}" if self.chunk_ema else "") + ")"
                   if self.chunk_net == "unet" else " with an MLP over the flattened chunk")
                + f", {len(self.train_seeds)} seeds x {self.n_eval} episodes")


PUSHT_FULL = PushTRecipe(name="pusht-full", n_demos=1000, n_steps=15000, batch_size=256, lr=3e-3, hidden=256, depth=3,
                         T=100, ddim_steps=10, ddim_eta=1.0, n_eval=100, train_seeds=(0, 1, 2, 3, 4), heads=PushTRecipe.HEADS,
                         first_seed_only=("flow matching, chunks",), one_demo_heads=("GMM, chunks", "diffusion, chunks"),
                         chunk_components=(20,))
"""Notebook 07 and ``course-il reproduce`` (measured in ``benchmarks/pusht_imitation.py``; see docs/exercises.md).

The mixture on chunks (``GMM, chunks``) takes K = 20, the least held-out NLL among K = 1, 2, 5, 10, 20 on seed
0 for both mixes (many / one: -26.6 / -27.2, -28.2 / -28.4, -29.4 / -29.7, -30.1 / -30.3, -30.5 / -30.8 per
chunk; mean max coverage, each K trained on the nine tenths of the demonstrations not held out, 0.75 / 0.81,
0.82 / 0.85, 0.83 / 0.88, 0.82 / 0.88, 0.88 / 0.91, against diffusion on chunks' 0.88 / 0.92 on the same seed);
about 210 CPU s of training. With chunks of Tp = 16, Ta = 8 (seed 0, many)
diffusion fell to 0.83 and the mixture (K = 20) reached 0.85, so the chunks stay at Tp = 8.

DDIM-10 samples at eta 1 (notebook 04's stochastic DDIM): on the trained U-Nets of seeds 10 and 11 (100 episodes
each) eta 1 gave mean max coverage 0.93 / 0.93 against eta 0's 0.89 / 0.88 (the mixture on chunks: 0.89 / 0.87),
the same gain as on ObstacleAvoid (``DIFFUSION_FULL``). Reported on the fresh seeds 10-14 with eta 1 (docs/exercises.md):
0.92 [0.91, 0.93], worst seed 0.91.

The chunked heads' U-Net (32/64 channels, kernel 5, 343k weights; 4000 steps of batch 256 at lr 2e-3 with 100
warm-up steps, cosine decay and a moving average of the weights, decay 0.999) was calibrated on the default
profile's seeds 0 and 1 (60 episodes each, mean max coverage, DDIM-10): 0.86 / 0.84 at lr 1e-3, 0.88 on seed 0
at lr 2e-3, against 0.43-0.52 for the eps-MLP over the flattened chunk and 0.71 for one-step diffusion; about
270 CPU s of training per seed on one thread (67 ms per step).

Every head is 3 x 256. A 3 x 128 eps-MLP for the diffusion head (``diffusion_hidden=128``, at about 0.4 of
the CPU per step) matched it on the calibration seeds 0-2 of the default profile (mean max coverage 0.70
[0.66, 0.74] against 0.71 [0.67, 0.76]) but not on the fresh seeds 10-12 of the full profile (0.68, 0.66,
0.64 against 3 x 256's 0.71 pooled over seeds 10-14), so the diffusion head keeps the width of the others.
The mixture needs its width too: 3 x 128 gave 0.73 / 0.70 on seeds 0 and 1 against 0.78 / 0.91."""

PUSHT_FAST = PUSHT_FULL.replace(name="pusht-fast", n_demos=40, n_steps=300, hidden=128, T=20, ddim_steps=5,
                                n_eval=8, train_seeds=(0,), chunk_steps=300, chunk_warmup=30)
"""Fast mode (COURSE_IL_FAST=1): CI and nbgrader run notebook 07 with it; the numbers are not the claims'."""


PUSHT_DEFAULT = PUSHT_FULL.replace(name="pusht-default", train_seeds=(0, 1, 2), n_eval=60,
                                   heads=("MSE", "GMM", "diffusion, chunks"), first_seed_only=("MSE", "GMM"),
                                   one_demo_heads=())
"""The default profile (``course-il reproduce``, ``make demo``): the full budget on three seeds for the claim's
head (diffusion on chunks, 250-450 CPU s of training per seed as the machine's speed drifts); MSE and the
mixture beside it on the first seed (the full profile runs them, and one-step diffusion, on every seed: on the
fresh seeds 10-14 MSE 0.52-0.65, the mixture 0.83-0.88, one-step diffusion 0.73-0.78); flow matching, MSE and
the mixture on chunks, and C3-PushT's second training on the one-demonstrator data (about 11 more CPU minutes
per seed), left to the full profile. Measured (``course-il reproduce --only pusht_heads``, 60 episodes per
seed, DDIM-10 at eta 1): diffusion on chunks 0.92 / 0.95 / 0.92 on seeds 0-2, pooled 0.93 [0.92, 0.94], so
C8-PushT holds here too; MSE 0.54 and the mixture 0.78 on seed 0; 1,551 CPU s in all."""


__all__ = ["PUSHT_DEFAULT", "PUSHT_FAST", "PUSHT_FULL", "ChunkDataset", "ChunkedAgent", "PushTRecipe", "check_horizons",
           "chunk_dataset"]
