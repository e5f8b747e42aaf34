"""Binned policy heads: discretized autoregressive, and the factorized baseline.

Each action dimension ``a_d`` in ``[low_d, high_d]`` is cut into ``N`` bins of
equal width, and the policy is a categorical distribution over bins. The two
heads differ in one thing only, what dimension ``d``'s logits may look at:

* :class:`AutoregressivePolicy`: ``pi(a | s) = prod_d pi(a_d | s, a_<d)``, the
  way a language model predicts tokens. One MLP computes the logits of every
  dimension from ``[obs, one-hot of the earlier bins, one-hot of d]``: the
  earlier dimensions' bins enter as one-hot vectors of length ``N`` in fixed
  slots (``D - 1`` slots; the slots of dimensions ``>= d`` are zero), and the
  one-hot of ``d`` tells the network which dimension it is predicting. So it
  can represent any joint distribution over the ``N^D`` bin combinations.
* :class:`FactorizedPolicy`: ``pi(a | s) = prod_d pi(a_d | s)``. One MLP gives
  all ``D x N`` logits from the state alone; its ``logits_fn`` is handed the
  earlier bins like the autoregressive one, and ignores them. It represents
  each dimension's modes, but not which combinations go together.

What is done with the logits is a plug-in: ``discretize_fn`` /
``undiscretize_fn`` (bins and their centres), ``log_prob_fn`` (teacher
forcing: ``ar_log_prob(logits_fn, obs, bins) -> (B,)``) and ``sample_fn``
(``ar_sample(logits_fn, obs, n_dims, generator, temperature) -> long (B, D)``)
are the exercises of notebook 03, passed in from the solutions or from a
student's notebook, so this module holds no answer::

    ex = course_il.exercises.load("solutions/03_autoregressive.ipynb")
    policy = make_policy(ex, obs_dim, act_dim, BINNED_FULL, seed=0)    # or kind="factorized"
    loss = nll_loss(policy, obs, act)                  # -mean log pi(a | s), one line
    act = policy.act(obs, generator=g)                 # (B, D) bin centres, sampled

Both heads use the *same* two functions for likelihood and sampling; for the
factorized head the chain rule simply multiplies independent factors.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from torch import nn

from course_il.policies.mlp import MLP, TorchAgent
from course_il.recipe import FAST, FULL, Recipe

LogitsFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
"""``logits_fn(obs (B, O), prev_bins long (B, d)) -> (B, N)``: dimension d's logits."""

PLUGINS = ("discretize_fn", "undiscretize_fn", "log_prob_fn", "sample_fn")
EXERCISES = {"discretize_fn": "discretize", "undiscretize_fn": "undiscretize",
             "log_prob_fn": "ar_log_prob", "sample_fn": "ar_sample"}


def plugins(ex: Any) -> dict[str, Callable]:
    """``{discretize_fn: ex.discretize, ...}`` from loaded exercises (``course_il.exercises.load``)."""
    return {key: ex[name] for key, name in EXERCISES.items()}


@dataclass(frozen=True)
class BinnedRecipe(Recipe):
    """The budget of a binned head: the shared recipe plus the number of bins."""

    n_bins: int = 11
    """bins per action dimension N"""
    temperature: float = 0.5
    """acting temperature: each factor is sampled from softmax(logits / T); 0 is greedy"""

    POSITIVE_INTS = ("n_bins",)

    def _validate(self) -> None:
        super()._validate()
        t = self.temperature
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not np.isfinite(t) or t < 0:
            self._bad("temperature", t, "a finite number >= 0 (0: greedy)")


class _BinnedPolicy(nn.Module):
    """What both heads share: the action box, the bins, the plug-ins, likelihood and acting."""

    def __init__(self, obs_dim: int, act_dim: int, n_bins: int, low: Any, high: Any, *,
                 discretize_fn: Callable | None, undiscretize_fn: Callable | None,
                 log_prob_fn: Callable | None, sample_fn: Callable | None, order: Any = None):
        super().__init__()
        if n_bins < 1 or act_dim < 1 or obs_dim < 1:
            raise ValueError(f"need obs_dim, act_dim, n_bins >= 1, got {obs_dim}, {act_dim}, {n_bins}")
        low_t = torch.tensor(np.array(low, dtype=np.float32)).reshape(-1)
        high_t = torch.tensor(np.array(high, dtype=np.float32)).reshape(-1)
        if low_t.shape != (act_dim,) or high_t.shape != (act_dim,) or not torch.all(high_t > low_t):
            raise ValueError(f"low and high must be ({act_dim},) with high > low, got {low_t.tolist()}, {high_t.tolist()}")
        self.obs_dim, self.act_dim, self.n_bins = obs_dim, act_dim, n_bins
        self.register_buffer("low", low_t)
        self.register_buffer("high", high_t)
        # the order in which the dimensions are predicted: bins live in that order, actions in the env's
        order = tuple(range(act_dim)) if order is None else tuple(int(i) for i in order)
        if sorted(order) != list(range(act_dim)):
            raise ValueError(f"order must be a permutation of 0..{act_dim - 1}, got {order}")
        self.order = order
        self._order = torch.tensor(order)
        self._inverse = torch.argsort(self._order)
        self.discretize_fn, self.undiscretize_fn = discretize_fn, undiscretize_fn
        self.log_prob_fn, self.sample_fn = log_prob_fn, sample_fn

    def _need(self, name: str) -> Callable:
        fn = getattr(self, name)
        if fn is None:
            raise RuntimeError(f"{type(self).__name__} was built without {name}: pass the notebook's "
                               f"{EXERCISES[name]} (e.g. **plugins(ex))")
        return fn

    @classmethod
    def for_env(cls, env_id: str, n_bins: int = 21, hidden: int = 256, depth: int = 2, seed: int | None = None,
                **kwargs: Any) -> _BinnedPolicy:
        """A head sized for a Box-action env, with its bounds, weights initialised from ``seed``."""
        env = gym.make(env_id)
        space = env.action_space
        obs_dim = int(np.prod(env.observation_space.shape))
        env.close()
        if not isinstance(space, gym.spaces.Box):
            raise ValueError(f"{env_id} has a {type(space).__name__} action space; a binned head needs a Box")
        with torch.random.fork_rng(devices=[], enabled=seed is not None):
            if seed is not None:
                torch.manual_seed(seed)
            return cls(obs_dim, int(np.prod(space.shape)), n_bins, space.low, space.high, hidden=hidden,
                       depth=depth, **kwargs)

    # ---------------------------------------------------------------- what the subclasses define

    def logits_fn(self, obs: torch.Tensor, prev_bins: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def _logits_fn_for(self, obs: torch.Tensor) -> LogitsFn:
        """The logits_fn handed to the plug-ins for this batch (the factorized head precomputes)."""
        return self.logits_fn

    # ---------------------------------------------------------------- likelihood and acting

    def bins(self, act: torch.Tensor) -> torch.Tensor:
        """act (B, D) -> long bins (B, D) in the prediction ``order``, by the plugged-in ``discretize``."""
        o = self._order
        return self._need("discretize_fn")(act[:, o], self.low[o], self.high[o], self.n_bins)

    def centres(self, bins: torch.Tensor) -> torch.Tensor:
        """long bins (B, D) in the prediction ``order`` -> bin centres (B, D) in the env's order."""
        o = self._order
        return self._need("undiscretize_fn")(bins, self.low[o], self.high[o], self.n_bins)[:, self._inverse]

    def log_prob(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """log pi(bins(a) | s) by teacher forcing: obs (B, O), act (B, D) -> (B,)."""
        return self._need("log_prob_fn")(self._logits_fn_for(obs), obs, self.bins(act))

    def sample_bins(self, obs: torch.Tensor, generator: torch.Generator | None = None,
                    temperature: float = 1.0) -> torch.Tensor:
        """long bins (B, D), one dimension at a time (plugged-in ``ar_sample``)."""
        return self._need("sample_fn")(self._logits_fn_for(obs), obs, self.act_dim, generator=generator,
                                       temperature=temperature)

    @torch.no_grad()
    def act(self, obs: torch.Tensor, generator: torch.Generator | None = None, temperature: float = 1.0) -> torch.Tensor:
        """Sampled actions (B, D): the centres of the sampled bins. ``temperature=0``: the argmax of each
        dimension in turn (greedy)."""
        return self.centres(self.sample_bins(obs, generator, temperature))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Greedy actions (B, D) (temperature 0), so the head also works where a deterministic policy is expected."""
        return self.act(obs, temperature=0.0)


class AutoregressivePolicy(_BinnedPolicy):
    """``pi(a | s) = prod_d pi(a_d | s, a_<d)`` over ``N`` bins per dimension (see the module docstring).

    The network's input for dimension ``d`` is ``[obs (O), one-hot bins of dims 0..d-1 in D - 1 slots of N
    (zeros from slot d on), one-hot of d (D)]`` and its output the ``N`` logits of dimension ``d``.
    """

    def __init__(self, obs_dim: int, act_dim: int, n_bins: int = 21, low: Any = -1.0, high: Any = 1.0,
                 hidden: int = 256, depth: int = 2, *, discretize_fn: Callable | None = None,
                 undiscretize_fn: Callable | None = None, log_prob_fn: Callable | None = None,
                 sample_fn: Callable | None = None, order: Any = None):
        low = np.broadcast_to(np.asarray(low, dtype=np.float32), (act_dim,))
        high = np.broadcast_to(np.asarray(high, dtype=np.float32), (act_dim,))
        super().__init__(obs_dim, act_dim, n_bins, low, high, discretize_fn=discretize_fn,
                         undiscretize_fn=undiscretize_fn, log_prob_fn=log_prob_fn, sample_fn=sample_fn,
                         order=order)
        self.in_dim = obs_dim + (act_dim - 1) * n_bins + act_dim
        self.net = MLP(self.in_dim, n_bins, hidden, depth)
        self.hidden, self.depth = hidden, depth

    def encode(self, obs: torch.Tensor, prev_bins: torch.Tensor) -> torch.Tensor:
        """The network input for dimension ``d = prev_bins.shape[1]``: (B, O + (D-1) N + D)."""
        b, d = obs.shape[0], prev_bins.shape[1]
        if prev_bins.ndim != 2 or prev_bins.shape[0] != b or not 0 <= d < self.act_dim:
            raise ValueError(f"logits_fn: prev_bins must be (B, d) = ({b}, d) with 0 <= d < {self.act_dim}, "
                             f"got {tuple(prev_bins.shape)}")
        slots = obs.new_zeros(b, (self.act_dim - 1) * self.n_bins)  # (B, (D-1) N)
        if d:
            onehot = nn.functional.one_hot(prev_bins.long(), self.n_bins).to(obs.dtype)  # (B, d, N)
            slots[:, : d * self.n_bins] = onehot.reshape(b, d * self.n_bins)
        which = obs.new_zeros(b, self.act_dim)
        which[:, d] = 1.0
        return torch.cat([obs, slots, which], dim=1)

    def logits_fn(self, obs: torch.Tensor, prev_bins: torch.Tensor) -> torch.Tensor:
        """Dimension ``d = prev_bins.shape[1]``'s logits (B, N), given the earlier bins (B, d)."""
        return self.net(self.encode(obs, prev_bins))


class FactorizedPolicy(_BinnedPolicy):
    """``pi(a | s) = prod_d pi(a_d | s)``: independent categorical heads, one MLP giving (B, D, N) logits."""

    def __init__(self, obs_dim: int, act_dim: int, n_bins: int = 21, low: Any = -1.0, high: Any = 1.0,
                 hidden: int = 256, depth: int = 2, *, discretize_fn: Callable | None = None,
                 undiscretize_fn: Callable | None = None, log_prob_fn: Callable | None = None,
                 sample_fn: Callable | None = None, order: Any = None):
        low = np.broadcast_to(np.asarray(low, dtype=np.float32), (act_dim,))
        high = np.broadcast_to(np.asarray(high, dtype=np.float32), (act_dim,))
        super().__init__(obs_dim, act_dim, n_bins, low, high, discretize_fn=discretize_fn,
                         undiscretize_fn=undiscretize_fn, log_prob_fn=log_prob_fn, sample_fn=sample_fn,
                         order=order)
        self.net = MLP(obs_dim, act_dim * n_bins, hidden, depth)
        self.hidden, self.depth = hidden, depth

    def all_logits(self, obs: torch.Tensor) -> torch.Tensor:
        """(B, D, N): every dimension's logits, from the state alone."""
        return self.net(obs).reshape(obs.shape[0], self.act_dim, self.n_bins)

    def logits_fn(self, obs: torch.Tensor, prev_bins: torch.Tensor) -> torch.Tensor:
        """Dimension ``d = prev_bins.shape[1]``'s logits (B, N); the earlier bins' *values* are ignored."""
        return self.all_logits(obs)[:, prev_bins.shape[1]]

    def _logits_fn_for(self, obs: torch.Tensor) -> LogitsFn:
        logits = self.all_logits(obs)  # one forward pass serves every dimension
        return lambda o, prev: logits[:, prev.shape[1]]


HEADS: dict[str, type[_BinnedPolicy]] = {"autoregressive": AutoregressivePolicy, "factorized": FactorizedPolicy}

# the binned heads' budgets (calibrated in course_il/experiments/autoregressive.py)
BINNED_FULL = BinnedRecipe.from_recipe(FULL, n_steps=2000, hidden=128, depth=2, lr=3e-3, n_bins=11, n_eval=50)
BINNED_FAST = BinnedRecipe.from_recipe(FAST, n_steps=600, hidden=128, depth=2, lr=3e-3, n_bins=11, n_eval=20)


BINNED_DEFAULT = BINNED_FULL.replace(name="default", train_seeds=(0, 1, 2))


def make_policy(ex: Any, obs_dim: int, act_dim: int, recipe: BinnedRecipe, seed: int | None = 0, *,
                kind: str = "autoregressive", low: Any = -1.0, high: Any = 1.0, order: Any = None) -> _BinnedPolicy:
    """The binned head a recipe describes (``recipe.n_bins`` bins per dimension, an MLP of ``recipe.depth``
    hidden layers of ``recipe.hidden`` units), with ``ex``'s ``discretize``, ``undiscretize``, ``ar_log_prob``
    and ``ar_sample`` (notebook 03's) as plug-ins, its weights drawn from ``seed`` (None: from torch's global
    RNG). ``kind``: a key of :data:`HEADS`; ``low``, ``high``: the action box (the kit's [-1, 1]^D);
    ``order``: the order in which the dimensions are predicted (default 0, 1, ...)."""
    if kind not in HEADS:
        raise ValueError(f"kind must be one of {tuple(HEADS)}, got {kind!r}")
    with torch.random.fork_rng(devices=[], enabled=seed is not None):
        if seed is not None:
            torch.manual_seed(seed)
        return HEADS[kind](obs_dim, act_dim, recipe.n_bins, low, high, hidden=recipe.hidden, depth=recipe.depth,
                           order=order, **plugins(ex))


def nll_loss(policy: _BinnedPolicy, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
    """The training loss of both heads: ``-mean_b log pi(bins(a_b) | s_b)`` (cross-entropy per dimension, summed)."""
    return -policy.log_prob(obs, act).mean()


def binned_agent(policy: _BinnedPolicy, seed: int = 0, temperature: float = BinnedRecipe.temperature,
                 name: str | None = None) -> TorchAgent:
    """A seeded agent that samples the head at ``temperature`` (default the recipe's 0.5; 0: greedy)."""
    return TorchAgent(policy, seed=seed, name=name, temperature=temperature)


__all__ = ["AutoregressivePolicy", "BINNED_DEFAULT", "BINNED_FAST", "BINNED_FULL", "BinnedRecipe", "FactorizedPolicy", "HEADS",
           "LogitsFn", "binned_agent", "make_policy", "nll_loss", "plugins"]
