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

Two details decide whether maximum likelihood finds both modes of a bimodal
data set or collapses onto one wide component (see notebook 02):

* **a floor on the standard deviation** (``min_std``, default 0.05): the
  demonstrators' forward speed is nearly deterministic (std ~0.01), so without
  a floor the first component to sharpen along it wins every sample's
  responsibility, and a component that started elsewhere never gets pulled
  back. The floor is soft (``log_std = log(min_std) + softplus(raw - log(min_std))``),
  so gradients never vanish at it.
* **spread initial means** (``mean_init="spread"``): the bias of the mean
  layer starts at ``K`` different points of the action box (a fixed,
  seed-independent pattern), the output weights start small, so every
  component begins near a different part of the action space and some are
  near each mode.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from course_il.policies.mlp import MLP
from course_il.recipe import FAST, FULL, Recipe

LogProbFn = Callable[[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]
SampleFn = Callable[..., torch.Tensor]

ACT_MODES = ("sample", "mean_of_likeliest")


def spread_means(n_components: int, act_dim: int, radius: float = 0.5) -> torch.Tensor:
    """A fixed, deterministic pattern of ``K`` points in ``[-radius, radius]^D``: (K, D).

    Component ``k`` sits at ``radius * cos(2 pi k / K + pi / 4 - d pi / 2)``
    along dimension ``d``: for D = 2 a circle of ``K`` points turned by 45
    degrees, so that even two components differ in every action dimension
    (``(+r, +r) / sqrt 2`` and ``(-r, -r) / sqrt 2``). With K = 1 the mean starts at 0.
    """
    if n_components == 1:
        return torch.zeros(1, act_dim)
    k = torch.arange(n_components, dtype=torch.float32)[:, None]             # (K, 1)
    phase = torch.arange(act_dim, dtype=torch.float32)[None, :] * (math.pi / 2)  # (1, D): cos, sin, ...
    return radius * torch.cos(2 * math.pi * k / n_components + math.pi / 4 - phase)         # (K, D)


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
        mean_init: ``"spread"`` (the means start at :func:`spread_means`) or
            ``"default"`` (PyTorch's initialisation: all means start near 0).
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
        mean_init: str = "default",
        logit_scale: float = 1.0,
        seed: int | None = None,
    ):
        super().__init__()
        if n_components < 1:
            raise ValueError(f"n_components must be >= 1, got {n_components}")
        if not min_std > 0 or not math.log(min_std) < max_log_std:
            raise ValueError(f"need 0 < min_std < exp(max_log_std), got min_std={min_std}, max_log_std={max_log_std}")
        if mean_init not in ("spread", "default"):
            raise ValueError(f"mean_init must be 'spread' or 'default', got {mean_init!r}")
        self.obs_dim, self.act_dim, self.n_components = obs_dim, act_dim, n_components
        self.hidden, self.depth = hidden, depth
        self.min_std, self.max_log_std, self.mean_init = float(min_std), float(max_log_std), mean_init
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
            if mean_init == "spread":
                self.means_head.weight.mul_(0.1)
                self.means_head.bias.copy_(spread_means(K, D).reshape(-1))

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

    POSITIVE_INTS = ("n_components",)

    def _validate(self) -> None:
        super()._validate()
        for name in ("min_std", "logit_scale", "temperature"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                self._bad(name, v, "a finite number > 0")

    def make_policy(self, obs_dim: int, act_dim: int, log_prob_fn: LogProbFn, sample_fn: SampleFn,
                    seed: int | None = None) -> GMMPolicy:
        """The :class:`GMMPolicy` this recipe describes, with the two plug-ins."""
        return GMMPolicy(obs_dim, act_dim, self.n_components, self.hidden, self.depth, log_prob_fn=log_prob_fn,
                         sample_fn=sample_fn, min_std=self.min_std, logit_scale=self.logit_scale, seed=seed)


GMM_FULL = GMMRecipe.from_recipe(FULL, name="gmm-full", n_components=5, hidden=128, n_steps=6000, lr=2e-3,
                                temperature=0.5)
"""The GMM's budget in ``course-il reproduce`` and notebook 02 (calibrated: see docs/exercises.md)."""
GMM_FAST = GMMRecipe.from_recipe(FAST, name="gmm-fast", n_components=5, hidden=128, n_steps=1500, lr=2e-3,
                                temperature=0.5)
"""Fast mode (COURSE_IL_FAST=1): the notebook runs, the numbers are not the claims'."""


def gmm_profile(fast: bool | None = None) -> GMMRecipe:
    """``GMM_FAST`` or ``GMM_FULL``; ``fast=None`` asks :func:`course_il.fast_mode`."""
    if fast is None:
        from course_il import fast_mode

        fast = fast_mode()
    return GMM_FAST if fast else GMM_FULL


def gmm_policy_for_env(env_id: str, n_components: int = 5, hidden: int = 64, depth: int = 2, **kwargs) -> GMMPolicy:
    """A :class:`GMMPolicy` sized for a continuous-action environment."""
    import gymnasium as gym
    import numpy as np

    env = gym.make(env_id)
    obs_dim = int(np.prod(env.observation_space.shape))
    act_dim = int(np.prod(env.action_space.shape))
    env.close()
    return GMMPolicy(obs_dim, act_dim, n_components, hidden, depth, **kwargs)


__all__ = ["ACT_MODES", "GMM_FAST", "GMM_FULL", "GMMPolicy", "GMMRecipe", "gmm_policy_for_env", "gmm_profile",
           "nll_loss", "spread_means"]
