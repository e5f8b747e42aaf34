"""A Gaussian-mixture policy head: pi_theta(a | s) = sum_k w_k(s) N(a; mu_k(s), diag sigma_k(s)^2).

The network is notebook 01's MLP; only the *output distribution* changes. The
trunk maps a state to ``K`` mixture logits, ``K`` means and ``K`` log-stds per
action dimension. What to do with them is a plug-in: ``log_prob_fn`` (the
density, used for the negative log-likelihood) and ``sample_fn`` (drawing an
action) are the two exercises of notebook 02, passed in from the solutions or
from a student's notebook, so this module holds no answer::

    ex = course_il.exercises.load("solutions/02_gaussian_mixtures.ipynb")
    policy = GMMPolicy(obs_dim, act_dim, n_components=5,
                       log_prob_fn=ex.gmm_log_prob, sample_fn=ex.gmm_sample)
    loss = -policy.log_prob(obs, act).mean()          # the NLL, one line
    act = policy.act(obs, generator=g)                 # (B, D), sampled

Three details decide whether maximum likelihood finds both modes of a bimodal
data set or collapses onto one wide component (notebook 02, "mixture collapse"):

* **where the means start** (:meth:`GMMPolicy.init_means_from`): at K
  spread-out demonstrated actions (farthest-point selection), so each mode has
  a component near its own data before any component can win every sample's
  responsibility. On many-demonstrator ObstacleAvoid this took the training
  seeds on which PyTorch's default initialisation collapsed (3 % success) to
  100 %.
* **a floor on the standard deviation** (``min_std``, default 0.05): the
  demonstrators' forward speed is deterministic, so without a floor the first
  component to sharpen along it explains every sample far better than the
  others. The floor is soft (``log_std = log(min_std) + softplus(raw - log(min_std))``),
  so gradients never vanish at it.
* **enough components, width and steps** (``GMM_FULL``: K=5, 128 units, 6000 steps).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from course_il.policies.mlp import MLP, env_dims
from course_il.recipe import FAST, FULL, Recipe

LogProbFn = Callable[[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]
SampleFn = Callable[..., torch.Tensor]

ACT_MODES = ("sample", "mean_of_likeliest")


class GMMPolicy(nn.Module):
    """Gaussian-mixture policy: obs (B, O) -> logits (B, K), means (B, K, D), log_stds (B, K, D).

    Args:
        obs_dim, act_dim: O and D.
        n_components: K, the number of mixture components (1 is a single Gaussian
            with a learned, state-dependent variance).
        hidden, depth: the MLP trunk (``depth`` hidden layers of ``hidden`` units).
        log_prob_fn: ``gmm_log_prob(logits, means, log_stds, act) -> (B,)``.
        sample_fn: ``gmm_sample(logits, means, log_stds, generator=None) -> (B, D)``.
        min_std: the soft floor on every component's standard deviation (> 0).
        max_log_std: an upper clamp on the log-std (a component wider than
            ``exp(2) = 7.4`` action units is useless in a box of width 2).
        seed: if given, the weights are initialised from it (global RNG untouched).
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        n_components: int = 5,
        hidden: int = 64,
        depth: int = 2,
        *,
        log_prob_fn: LogProbFn | None = None,
        sample_fn: SampleFn | None = None,
        min_std: float = 0.05,
        max_log_std: float = 2.0,
        logit_scale: float = 1.0,
        seed: int | None = None,
    ):
        super().__init__()
        if n_components < 1:
            raise ValueError(f"n_components must be >= 1, got {n_components}")
        if not min_std > 0 or not math.log(min_std) < max_log_std:
            raise ValueError(f"need 0 < min_std < exp(max_log_std), got min_std={min_std}, max_log_std={max_log_std}")
        self.obs_dim, self.act_dim, self.n_components = obs_dim, act_dim, n_components
        self.hidden, self.depth = hidden, depth
        self.min_std, self.max_log_std = float(min_std), float(max_log_std)
        self.log_prob_fn, self.sample_fn = log_prob_fn, sample_fn
        if not logit_scale > 0:
            raise ValueError(f"logit_scale must be > 0, got {logit_scale}")
        self.logit_scale = float(logit_scale)
        K, D = n_components, act_dim
        with torch.random.fork_rng(devices=[], enabled=seed is not None):
            if seed is not None:
                torch.manual_seed(seed)
            self.trunk = MLP(obs_dim, hidden, hidden, depth - 1) if depth >= 1 else nn.Identity()
            width = hidden if depth >= 1 else obs_dim
            self.logits_head = nn.Linear(width, K)
            self.means_head = nn.Linear(width, K * D)
            self.log_stds_head = nn.Linear(width, K * D)
        with torch.no_grad():
            self.logits_head.weight.mul_(0.1 / self.logit_scale)   # start with (nearly) equal weights
            self.logits_head.bias.zero_()
            self.log_stds_head.weight.mul_(0.1)
            self.log_stds_head.bias.fill_(math.log(0.3))  # components start wide enough to see both modes

    @torch.no_grad()
    def init_means_from(self, act: torch.Tensor, max_candidates: int = 4096) -> torch.Tensor:
        """Start the K means at K spread-out demonstrated actions: (K, D), the chosen actions.

        Farthest-point selection (deterministic): the first is the demonstrated action nearest to their
        average, each next one the action farthest from those chosen so far. The mean layer's bias is set
        to them and its weights shrunk, so every component starts near a different demonstrated action.
        On ObstacleAvoid that puts components at the lateral extremes (hard left, hard right) besides the
        straight-ahead one, so the two ways round each start with components of their own.
        """
        act = torch.as_tensor(act, dtype=torch.float32).reshape(-1, self.act_dim)
        if len(act) > max_candidates:  # an even subsample, deterministic
            act = act[torch.linspace(0, len(act) - 1, max_candidates).long()]
        chosen = [int(torch.argmin(((act - act.mean(0)) ** 2).sum(-1)))]
        dist = ((act - act[chosen[0]]) ** 2).sum(-1)
        for _ in range(1, self.n_components):
            chosen.append(int(torch.argmax(dist)))
            dist = torch.minimum(dist, ((act - act[chosen[-1]]) ** 2).sum(-1))
        centres = act[chosen]                                              # (K, D)
        self.means_head.weight.mul_(0.1)
        self.means_head.bias.copy_(centres.reshape(-1))
        return centres

    # ------------------------------------------------------------------ the distribution

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """obs (B, O) -> logits (B, K), means (B, K, D), log_stds (B, K, D)."""
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            raise ValueError(f"GMMPolicy expects obs of shape (B, {self.obs_dim}), got {tuple(obs.shape)}")
        B, K, D = obs.shape[0], self.n_components, self.act_dim
        h = F.relu(self.trunk(obs)) if self.depth >= 1 else obs  # (B, H)
        logits = self.logit_scale * self.logits_head(h)           # (B, K)
        means = self.means_head(h).view(B, K, D)                  # (B, K, D)
        raw = self.log_stds_head(h).view(B, K, D)
        floor = math.log(self.min_std)
        log_stds = (floor + F.softplus(raw - floor)).clamp(max=self.max_log_std)  # >= log(min_std)
        return logits, means, log_stds

    def log_prob(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """log pi_theta(act | obs): (B,), computed by the plug-in ``log_prob_fn``."""
        if self.log_prob_fn is None:
            raise RuntimeError("GMMPolicy has no log_prob_fn: pass log_prob_fn=gmm_log_prob (notebook 02)")
        return self.log_prob_fn(*self(obs), act)

    def weights(self, obs: torch.Tensor) -> torch.Tensor:
        """Mixture weights w_k(s): (B, K)."""
        return torch.softmax(self(obs)[0], dim=-1)

    @torch.no_grad()
    def act(self, obs: torch.Tensor, generator: torch.Generator | None = None, mode: str = "sample",
            temperature: float = 1.0) -> torch.Tensor:
        """An action per state, (B, D), clipped to the action box [-1, 1].

        ``mode="sample"`` draws from the mixture with the plug-in ``sample_fn``
        and ``generator`` (a new component may be chosen at every step);
        ``"mean_of_likeliest"`` returns the mean of the component with the
        largest weight (deterministic: it needs no ``sample_fn``).
        ``temperature`` < 1 sharpens the sampled mixture as in Sketch-RNN:
        the logits are divided by it and every standard deviation multiplied
        by it (1 samples the learned mixture; towards 0 it approaches
        ``"mean_of_likeliest"``).
        """
        if not temperature > 0:
            raise ValueError(f"temperature must be > 0, got {temperature!r}")
        logits, means, log_stds = self(obs)
        if temperature != 1.0:
            logits, log_stds = logits / temperature, log_stds + math.log(temperature)
        if mode == "sample":
            if self.sample_fn is None:
                raise RuntimeError("GMMPolicy has no sample_fn: pass sample_fn=gmm_sample (notebook 02)")
            out = self.sample_fn(logits, means, log_stds, generator=generator)
        elif mode == "mean_of_likeliest":
            k = logits.argmax(dim=-1)                             # (B,)
            out = means[torch.arange(means.shape[0]), k]          # (B, D)
        else:
            raise ValueError(f"mode must be one of {ACT_MODES}, got {mode!r}")
        return out.clamp(-1.0, 1.0)


def nll_loss(policy: GMMPolicy, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
    """The negative log-likelihood of a minibatch, ``-mean_b log pi_theta(a_b | s_b)``: a ``loss_fn`` for
    :func:`course_il.train.train_loop` (it uses the policy's plug-in ``log_prob_fn``)."""
    return -policy.log_prob(obs, act).mean()


@dataclass(frozen=True)
class GMMRecipe(Recipe):
    """A behavior-cloning budget plus the Gaussian-mixture head's own settings."""

    n_components: int = 5
    """mixture components K"""
    min_std: float = 0.05
    """soft floor on every component's standard deviation"""
    logit_scale: float = 1.0
    """multiplier of the logits head's output (see GMMPolicy)"""
    temperature: float = 1.0
    """sampling temperature of the agent (1: the learned mixture)"""
    mean_init: str = "data"
    """"data": the means start at K spread-out demonstrated actions (GMMPolicy.init_means_from); "default": near 0"""

    POSITIVE_INTS = ("n_components",)

    def _validate(self) -> None:
        super()._validate()
        for name in ("min_std", "logit_scale", "temperature"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                self._bad(name, v, "a finite number > 0")
        if self.mean_init not in ("data", "default"):
            self._bad("mean_init", self.mean_init, '"data" or "default"')

    def make_policy(self, obs_dim: int, act_dim: int, log_prob_fn: LogProbFn, sample_fn: SampleFn,
                    seed: int | None = None, actions: torch.Tensor | None = None) -> GMMPolicy:
        """:func:`make_policy` with the two plug-ins passed one by one (notebook 08 builds its head so)."""
        ex = SimpleNamespace(gmm_log_prob=log_prob_fn, gmm_sample=sample_fn)
        return make_policy(ex, obs_dim, act_dim, self, seed, actions=actions)


GMM_FULL = GMMRecipe.from_recipe(FULL, name="gmm-full", n_components=5, hidden=128, n_steps=6000, lr=2e-3)
"""The GMM's budget in ``course-il reproduce`` and notebook 02 (calibrated: see docs/exercises.md)."""
GMM_FAST = GMMRecipe.from_recipe(FAST, name="gmm-fast", n_components=5, hidden=128, n_steps=3000, lr=2e-3,
                                n_demos=40, n_eval=20, temperature=0.5)
"""Fast mode (COURSE_IL_FAST=1): a quick look whose numbers point the way (calibrated on seeds 0-2, 20
episodes each: ObstacleAvoid K=5 at 1500 steps 80 % against K=1's 0 %; the Highway needs 3000 steps,
43 % against MSE's 0 %, where 2000 give 0 %). Sampling at temperature 0.5: an undertrained mixture's
components are still wide, and at 1 it reaches 20 % on ObstacleAvoid in 1500 steps."""


GMM_DEFAULT = GMM_FULL.replace(name="gmm-default", train_seeds=(0, 1, 2), n_eval=60)
"""The default profile (``course-il reproduce``, ``make demo``): the full budget on three seeds."""


def make_policy(ex: Any, obs_dim: int, act_dim: int, recipe: Recipe, seed: int | None = 0, *,
                actions: torch.Tensor | None = None) -> GMMPolicy:
    """The :class:`GMMPolicy` a recipe describes, with ``ex``'s ``gmm_log_prob`` and ``gmm_sample`` (notebook
    02's) as plug-ins, its weights drawn from ``seed`` (None: from torch's global RNG); with
    ``mean_init="data"`` and the demonstrated ``actions`` (N, D), its means start at K of them
    (``init_means_from``). ``recipe``: a :class:`GMMRecipe`, or any recipe with ``n_components``
    (``PushTRecipe``), whose missing head fields take :class:`GMMRecipe`'s defaults."""
    policy = GMMPolicy(obs_dim, act_dim, recipe.n_components, recipe.hidden, recipe.depth,
                       log_prob_fn=ex.gmm_log_prob, sample_fn=ex.gmm_sample,
                       min_std=getattr(recipe, "min_std", GMMRecipe.min_std),
                       logit_scale=getattr(recipe, "logit_scale", GMMRecipe.logit_scale), seed=seed)
    if getattr(recipe, "mean_init", GMMRecipe.mean_init) == "data" and actions is not None:
        policy.init_means_from(actions)
    return policy


def gmm_policy_for_env(env_id: str, n_components: int = 5, hidden: int = 64, depth: int = 2, **kwargs) -> GMMPolicy:
    """A :class:`GMMPolicy` sized for a continuous-action environment (the checks of notebook 02 build theirs so)."""
    return GMMPolicy(*env_dims(env_id), n_components, hidden, depth, **kwargs)


__all__ = ["ACT_MODES", "GMM_DEFAULT", "GMM_FAST", "GMM_FULL", "GMMPolicy", "GMMRecipe", "gmm_policy_for_env",
           "make_policy", "nll_loss"]
