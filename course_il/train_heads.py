"""Train and evaluate the policy heads of notebooks 02 and 03 with a notebook's exercise functions.

The runs a notebook makes once and ``course-il reproduce`` repeats over the training seeds
(``course_il.experiments.gmm`` and ``course_il.experiments.autoregressive``):

- :func:`train_gmm`: a Gaussian-mixture head (``GMMPolicy`` with ``gmm_log_prob`` and ``gmm_sample`` as
  plug-ins) trained with ``train_loop`` on the NLL of ``recipe.n_demos`` demonstrations; trained once per
  process for the same arguments. :func:`evaluate_head` evaluates a head's seeded agent, timing its actions.
- :func:`train_head`: a binned head (autoregressive or factorized, with ``discretize``, ``undiscretize``,
  ``ar_log_prob`` and ``ar_sample`` as plug-ins) trained with ``train_loop``; :func:`bins_sweep` trains and
  evaluates both against the number of bins.
"""

from __future__ import annotations

import time
from typing import Any

import torch

from course_il.decisions import HIGHWAY, OBSTACLE, DecisionStates, inconsistent_rate
from course_il.evaluate import eval_seed, evaluate


# ------------------------------------------------------------------ Gaussian mixtures (notebook 02)


_TRAINED: dict = {}
"""GMM policies trained in this process, by (env, mix, exercises, recipe, seed): C2-GMM-Highway's and C3's
K = 5 runs are one training (reproduce.JOB_GROUPS keeps both experiments in one worker)"""


def train_gmm(env_id: str, mix: str, ex, recipe, seed: int, **changes):
    """One GMM policy trained with the kit's ``train_loop`` on ``mix`` demos: a ``TrainedPolicy``.

    The same arguments give the same policy, so a second call returns the first one's (trained once per
    process); evaluating it does not change it."""
    recipe = recipe.replace(**changes) if changes else recipe
    key = (env_id, mix, id(ex), recipe, seed)
    if key not in _TRAINED:
        _TRAINED[key] = (_train_gmm(env_id, mix, ex, recipe, seed), ex)  # ex kept alive: its id stays its own
    return _TRAINED[key][0]


def _train_gmm(env_id: str, mix: str, ex, recipe, seed: int):
    from course_il.data import collect_demos
    from course_il.experts import mixes
    from course_il.policies.gmm import make_policy as make_gmm, nll_loss
    from course_il.train import train_bc, train_loop

    demos = collect_demos(env_id, mixes(env_id)[mix], recipe.n_demos, seed=seed, progress=False)

    def make_policy(obs_dim: int, act_dim: int, r) -> torch.nn.Module:  # train_bc seeds torch's RNG around it
        return make_gmm(ex, obs_dim, act_dim, r, seed=None, actions=demos.tensors()[1])

    return train_bc(env_id, mixes(env_id)[mix], train_loop, nll_loss, recipe, seed=seed, make_policy=make_policy,
                    demos=demos)


def evaluate_head(env_id: str, policy, recipe, seed: int, **act_kwargs):
    """(EvalResult with trajectories, ms per action) of a policy head's seeded agent."""
    from course_il.policies import TorchAgent

    t0 = time.perf_counter()
    res = evaluate(env_id, TorchAgent(policy, seed=seed, **act_kwargs), n_episodes=recipe.n_eval,
                   seed=eval_seed(seed), keep_trajectories=True)
    steps = sum(len(t) for t in res.trajectories)
    return res, 1000 * (time.perf_counter() - t0) / max(1, steps)

# ------------------------------------------------------------------ binned heads (notebook 03)


ORDER = {HIGHWAY: (0, 1), OBSTACLE: (1, 0)}
"""the order in which the autoregressive head predicts the dimensions: the one that decides the mode first
(Highway: steering, then acceleration; ObstacleAvoid: sideways velocity vy, then forward vx). On
ObstacleAvoid the order (vx, vy) trained as well on four of five seeds but stalled in the chambers' corners
on the fifth (seed 2: 32 % success; (vy, vx): 100 %)."""


def make_head(kind: str, env_id: str, recipe, seed: int, ex) -> Any:
    """A binned head (``kind``: "autoregressive" or "factorized") sized for ``env_id`` (its observation and
    action sizes, and its action box as the bins' bounds), in its :data:`ORDER`."""
    import gymnasium as gym
    import numpy as np

    from course_il.policies.autoregressive import make_policy

    env = gym.make(env_id)
    obs_dim = int(np.prod(env.observation_space.shape))
    space = env.action_space
    env.close()
    if not isinstance(space, gym.spaces.Box):
        raise ValueError(f"{env_id} has a {type(space).__name__} action space; a binned head needs a Box")
    return make_policy(ex, obs_dim, int(np.prod(space.shape)), recipe, seed, kind=kind, low=space.low,
                       high=space.high, order=ORDER.get(env_id))


def train_head(kind: str, env_id: str, demos, recipe, seed: int, ex) -> tuple[Any, list[float], float]:
    """Train one binned head on ``demos`` with the kit's ``train_loop``: (policy, losses, seconds)."""
    from course_il.policies.autoregressive import nll_loss
    from course_il.train import train_loop

    policy = make_head(kind, env_id, recipe, seed, ex)
    t0 = time.perf_counter()
    losses = train_loop(policy, nll_loss, demos, n_steps=recipe.n_steps, batch_size=recipe.batch_size, lr=recipe.lr,
                        generator=torch.Generator().manual_seed(seed))
    return policy, losses, time.perf_counter() - t0


def bins_sweep(env_id: str, demos, ds: DecisionStates | None, recipe, ex, n_bins_list=(5, 11, 21, 41),
               seed: int = 0, n_eval: int | None = None) -> list[dict[str, Any]]:
    """Success (and, with decision states, the inconsistent-action rate) of both heads against the number of bins."""
    from course_il.policies.autoregressive import binned_agent

    rows = []
    for n_bins in n_bins_list:
        r = recipe.replace(n_bins=n_bins)
        for kind in ("factorized", "autoregressive"):
            policy, _, seconds = train_head(kind, env_id, demos, r, seed, ex)
            res = evaluate(env_id, binned_agent(policy, seed=seed, temperature=r.temperature),
                           n_episodes=n_eval or r.n_eval, seed=eval_seed(seed))
            row = {"n_bins": n_bins, "head": kind, "success": res.success_rate, "train_s": seconds}
            if ds is not None:
                row["inconsistent"] = inconsistent_rate(policy, ds, temperature=r.temperature)["rate"]
            rows.append(row)
    return rows


__all__ = ["ORDER", "bins_sweep", "evaluate_head", "make_head", "train_gmm", "train_head"]
