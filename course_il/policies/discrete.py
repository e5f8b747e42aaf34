"""Classification policies for discrete actions (GridWorld): tabular and MLP.

A discrete policy outputs one logit per action, ``logits = policy(obs)`` of
shape (B, A), and is trained by cross-entropy on the expert's action indices
(:func:`cross_entropy_loss`, the discrete form of the lecture's
``min_θ -E log π_θ(a | s)``). ``act(obs, generator, epsilon)`` acts greedily —
the likeliest action, with exact ties broken at random, so a tabular policy in a
cell it never saw (all logits 0) moves uniformly at random — and with
probability ``epsilon`` takes a uniformly random action instead: the small
error rate ε of the lecture's compounding-error argument, set by hand so its
effect can be measured.

* :class:`TabularPolicy`: a table of logits, one row per cell, read through the
  observation's one-hot part (GridWorld's ``obs[2:]``). No generalisation: a
  cell without data keeps logits 0.
* :class:`DiscreteMLPPolicy`: an MLP on the whole observation (coordinates and
  one-hot), which generalises from the cells it saw to their neighbours.

Both plug into :class:`course_il.policies.TorchAgent` (``TorchAgent(policy,
seed, epsilon=0.02)``). :class:`CellTableAgent` is a fast stand-in for either on
GridWorld: it evaluates the network once on every cell and then acts by table
lookup (about 50x faster per step than a forward pass), with the same rule.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from course_il.policies.mlp import MLP


def _check_epsilon(epsilon: float) -> float:
    if isinstance(epsilon, bool) or not isinstance(epsilon, (int, float)) or not 0.0 <= float(epsilon) <= 1.0:
        raise ValueError(f"epsilon (the probability of a random action) must be in [0, 1], got {epsilon!r}")
    return float(epsilon)


class DiscretePolicy(nn.Module):
    """Base of the classification policies: ``forward(obs (B, O)) -> logits (B, A)``."""

    obs_dim: int
    n_actions: int
    epsilon: float = 0.0
    """default error rate of ``act``: the probability of a uniformly random action"""

    def _check_obs(self, obs: torch.Tensor) -> None:
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            raise ValueError(f"{type(self).__name__} expects obs of shape (B, {self.obs_dim}), got {tuple(obs.shape)}")

    @torch.no_grad()
    def act(self, obs: torch.Tensor, generator: torch.Generator | None = None, epsilon: float | None = None,
            sample: bool = False) -> torch.Tensor:
        """Actions (B,) int64 for obs (B, O).

        Greedy (argmax of the logits, exact ties broken uniformly at random), or
        with ``sample=True`` drawn from ``softmax(logits)``; then with probability
        ``epsilon`` (default: the policy's own ``epsilon`` attribute) each action
        is replaced by a uniformly random one. All draws come from ``generator``
        (the agent's own), so the same seed repeats them.
        """
        epsilon = _check_epsilon(self.epsilon if epsilon is None else epsilon)
        logits = self(obs)  # (B, A)
        B, A = logits.shape
        if sample:
            act = torch.multinomial(torch.softmax(logits, dim=-1), 1, generator=generator)[:, 0]
        else:
            best = logits == logits.max(dim=-1, keepdim=True).values  # (B, A) the tied maxima
            keys = torch.rand(B, A, generator=generator)
            act = torch.where(best, keys, torch.full_like(keys, -1.0)).argmax(dim=-1)
        if epsilon > 0:
            u = torch.rand(B, generator=generator)
            random_act = torch.randint(0, A, (B,), generator=generator)
            act = torch.where(u < epsilon, random_act, act)
        return act.long()


class TabularPolicy(DiscretePolicy):
    """One row of ``n_actions`` logits per cell, read through the observation's one-hot part.

    ``logits = obs[:, one_hot_start:] @ table`` (B, A); GridWorld's one-hot starts
    at index 2. The table starts at 0: a cell with no data stays uniform.
    """

    def __init__(self, obs_dim: int, n_actions: int = 4, one_hot_start: int = 2) -> None:
        super().__init__()
        if not 0 <= one_hot_start < obs_dim or n_actions < 2:
            raise ValueError(f"TabularPolicy needs 0 <= one_hot_start < obs_dim and n_actions >= 2, got "
                             f"obs_dim={obs_dim}, n_actions={n_actions}, one_hot_start={one_hot_start}")
        self.obs_dim, self.n_actions, self.one_hot_start = obs_dim, n_actions, one_hot_start
        self.table = nn.Parameter(torch.zeros(obs_dim - one_hot_start, n_actions))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        self._check_obs(obs)
        return obs[:, self.one_hot_start:] @ self.table  # (B, A)


class DiscreteMLPPolicy(DiscretePolicy):
    """An MLP from the whole observation to ``n_actions`` logits: (B, O) -> (B, A)."""

    def __init__(self, obs_dim: int, n_actions: int = 4, hidden: int = 64, depth: int = 2) -> None:
        super().__init__()
        self.body = MLP(obs_dim, n_actions, hidden, depth)
        self.obs_dim, self.n_actions, self.hidden, self.depth = obs_dim, n_actions, hidden, depth

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        self._check_obs(obs)
        return self.body(obs)  # (B, A)


def cross_entropy_loss(policy: nn.Module, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
    """``-mean_b log π_θ(a_b | s_b)`` for action indices act (B,) (or (B, 1)) int64: a scalar tensor."""
    act = act.reshape(-1).long()
    return nn.functional.cross_entropy(policy(obs), act)


def make_discrete_policy(kind: str, obs_dim: int, n_actions: int = 4, hidden: int = 64, depth: int = 2,
                         seed: int | None = None, epsilon: float = 0.0) -> DiscretePolicy:
    """``"tabular"`` or ``"mlp"`` with error rate ``epsilon``, initialised from ``seed``
    (torch's global RNG is left alone)."""
    if kind not in ("tabular", "mlp"):
        raise ValueError(f"kind must be 'tabular' or 'mlp', got {kind!r}")
    with torch.random.fork_rng(devices=[]):
        if seed is not None:
            torch.manual_seed(seed)
        policy = TabularPolicy(obs_dim, n_actions) if kind == "tabular" else DiscreteMLPPolicy(obs_dim, n_actions, hidden, depth)
    policy.epsilon = _check_epsilon(epsilon)
    return policy


class CellTableAgent:
    """A GridWorld agent that acts by table lookup: the policy evaluated once on every cell.

    ``CellTableAgent.from_policy(policy, env, epsilon=0.02, seed=0)``. Per cell it
    keeps the greedy action, or -1 where several logits tie (a tabular cell
    without data): there it draws uniformly, as :meth:`DiscretePolicy.act` does.
    With probability ``epsilon`` it acts uniformly at random. ``reset(seed)``
    re-seeds its NumPy generator. Refresh it after the policy is trained further.
    """

    def __init__(self, actions: np.ndarray, n_actions: int = 4, epsilon: float = 0.0, seed: int = 0,
                 one_hot_start: int = 2) -> None:
        self.actions = np.asarray(actions, dtype=np.int64)
        self.n_actions, self.epsilon, self.one_hot_start = int(n_actions), _check_epsilon(epsilon), one_hot_start
        self._actions_l = self.actions.tolist()
        self.rng = np.random.default_rng(seed)

    @classmethod
    @torch.no_grad()
    def from_policy(cls, policy: DiscretePolicy, env: Any, epsilon: float | None = None, seed: int = 0) -> CellTableAgent:
        env = getattr(env, "unwrapped", env)
        obs = torch.as_tensor(env.cell_to_obs(np.argwhere(np.ones(env.shape, dtype=bool))))  # (n_cells, O), row-major
        policy.eval()
        logits = policy(obs)
        best = logits == logits.max(dim=-1, keepdim=True).values
        actions = torch.where(best.sum(dim=-1) == 1, logits.argmax(dim=-1), torch.full_like(logits[:, 0], -1).long())
        epsilon = getattr(policy, "epsilon", 0.0) if epsilon is None else epsilon
        return cls(actions.numpy(), logits.shape[1], epsilon, seed)

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def act(self, obs: np.ndarray) -> int:
        cell = int(np.argmax(obs[self.one_hot_start:]))
        a = self._actions_l[cell]
        if a < 0 or (self.epsilon > 0 and self.rng.random() < self.epsilon):
            return int(self.rng.integers(self.n_actions))
        return a

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        return np.array([self.act(o) for o in np.asarray(obs)], dtype=np.int64)


__all__ = ["CellTableAgent", "DiscreteMLPPolicy", "DiscretePolicy", "TabularPolicy", "cross_entropy_loss",
           "make_discrete_policy"]
