"""The MLP backbone and the deterministic policy of behavior cloning."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

if TYPE_CHECKING:
    from course_il.recipe import Recipe


class MLP(nn.Module):
    """``depth`` hidden layers of ``hidden`` units with ReLU: (B, in_dim) -> (B, out_dim)."""

    def __init__(self, in_dim: int, out_dim: int, hidden: int = 64, depth: int = 2):
        super().__init__()
        if in_dim < 1 or out_dim < 1 or hidden < 1 or depth < 0:
            raise ValueError(
                f"MLP needs positive sizes, got in_dim={in_dim}, out_dim={out_dim}, hidden={hidden}, depth={depth}"
            )
        layers: list[nn.Module] = []
        width = in_dim
        for _ in range(depth):
            layers += [nn.Linear(width, hidden), nn.ReLU()]
            width = hidden
        layers.append(nn.Linear(width, out_dim))
        self.net = nn.Sequential(*layers)
        self.in_dim, self.out_dim = in_dim, out_dim

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class MLPPolicy(nn.Module):
    """Deterministic policy ``pi_theta(s)``: obs (B, O) -> act (B, D) in [-1, 1] (tanh output).

    The tanh keeps actions inside the action box the environments expect; a
    mean of two modes stays a mean, so the output layer does not change the
    lecture's point.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: int = 64, depth: int = 2):
        super().__init__()
        self.body = MLP(obs_dim, act_dim, hidden, depth)
        self.obs_dim, self.act_dim, self.hidden, self.depth = obs_dim, act_dim, hidden, depth

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            raise ValueError(f"MLPPolicy expects obs of shape (B, {self.obs_dim}), got {tuple(obs.shape)}")
        return torch.tanh(self.body(obs))  # (B, D)


def make_policy(ex: Any, obs_dim: int, act_dim: int, recipe: Recipe, seed: int | None = 0, *,
                tanh: bool = True) -> nn.Module:
    """The behavior-cloning head a recipe describes: an :class:`MLPPolicy` (obs (B, O) -> act (B, D), tanh
    into the action box) of ``recipe.depth`` hidden layers of ``recipe.hidden`` units, its weights drawn from
    ``seed`` (None: from torch's global RNG). ``tanh=False``: the bare :class:`MLP`, unbounded (PushT's MSE
    head, whose executor clips). ``ex`` is not used: this head takes no plug-in, and its loss (notebook 01's
    ``mse_bc_loss``) goes to ``train_loop``."""
    return _seeded(lambda: (MLPPolicy if tanh else MLP)(obs_dim, act_dim, recipe.hidden, recipe.depth), seed)


def env_dims(env_id: str) -> tuple[int, int]:
    """(obs_dim, act_dim) of an environment with a ``Box`` observation and action space: a head's sizes."""
    env = gym.make(env_id)
    obs_dim = int(np.prod(env.observation_space.shape))
    act_dim = int(np.prod(env.action_space.shape))
    env.close()
    return obs_dim, act_dim


def policy_for_env(env_id: str, hidden: int = 64, depth: int = 2, seed: int | None = None) -> MLPPolicy:
    """An ``MLPPolicy`` sized for a continuous-action environment, initialised from ``seed``.

    Kept beside :func:`make_policy` for notebooks 06 and 08 and the checks, which size the policy by the env."""
    env = gym.make(env_id)
    if not isinstance(env.action_space, gym.spaces.Box):
        raise ValueError(f"{env_id} has a {type(env.action_space).__name__} action space; MLPPolicy needs a Box")
    obs_dim = int(np.prod(env.observation_space.shape))
    act_dim = int(np.prod(env.action_space.shape))
    env.close()
    return _seeded(lambda: MLPPolicy(obs_dim, act_dim, hidden, depth), seed)


def _seeded(build: Callable[[], nn.Module], seed: int | None) -> nn.Module:
    """``build()`` with torch's RNG seeded with ``seed`` and given back afterwards (None: the global RNG, as is)."""
    if seed is None:
        return build()
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return build()


PAD_ROWS = 64


class TorchAgent:
    """Wraps a policy network as an agent: ``act(obs (O,)) -> (D,)`` and ``act_batch(obs (B, O)) -> (B, D)``, numpy.

    A deterministic network ``policy(obs (B, O)) -> (B, D)`` is simply called.
    A policy *head* with an ``act(obs, generator=None, **act_kwargs)`` method
    (Gaussian mixture, binned, diffusion) is called with the agent's own
    ``torch.Generator``, seeded with ``seed`` and re-seeded by ``reset(seed)``:
    the same seed gives the same actions, and torch's global RNG is not used.
    ``act_kwargs`` go to every call (``mode="mean_of_likeliest"``, ``n_steps=10``).
    Discrete heads may return long tensors; they come back as int64 arrays.
    """

    def __init__(self, policy: nn.Module, seed: int = 0, name: str | None = None, pad_rows: int = PAD_ROWS,
                 **act_kwargs):
        self.policy = policy
        self.pad_rows = int(pad_rows)
        """a deterministic network sees batches padded to a multiple of this (1: no padding)"""
        self.act_kwargs = act_kwargs
        self.name = name
        self.generator = torch.Generator().manual_seed(int(seed))
        self._stochastic = callable(getattr(policy, "act", None))

    def __repr__(self) -> str:
        return self.name or f"TorchAgent({type(self.policy).__name__})"

    def reset(self, seed: int | None = None) -> None:
        """Re-seed the agent's generator (a deterministic network keeps no episode state)."""
        if seed is not None:
            self.generator.manual_seed(int(seed))

    @torch.no_grad()
    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """obs (B, O) -> act (B, D) (or (B,) for a discrete head)."""
        self.policy.eval()
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        if self._stochastic:
            out = self.policy.act(x, generator=self.generator, **self.act_kwargs)
        else:
            # torch's CPU matmul sums in an order that depends on the number of rows below 64; padding
            # to whole blocks of 64 makes a row's action independent of how many episodes are live, so
            # batched and one-at-a-time rollouts of a deterministic policy agree bit for bit
            n = x.shape[0]
            rows = -(-n // self.pad_rows) * self.pad_rows
            out = self.policy(torch.cat([x, x.new_zeros(rows - n, *x.shape[1:])]) if rows > n else x)[:n]
        out = out.detach()
        if out.dtype in (torch.int64, torch.int32, torch.long):
            return out.numpy().astype(np.int64)
        return out.numpy().astype(np.float32)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.act_batch(np.asarray(obs, dtype=np.float32).reshape(1, -1))[0]
