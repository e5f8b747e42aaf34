"""Train and evaluate the policy heads with a notebook's exercise functions: the runs a notebook makes once and
``course-il reproduce`` repeats over the training seeds (``course_il.experiments``).

- :func:`train_and_evaluate`: the experiments' one loop over the training seeds: train a head, evaluate its
  agents (one per sampler or temperature), and keep each seed's plain record (:func:`evaluate_run`) beside
  the trained policy and its episodes (:class:`HeadRuns`).
- :func:`evaluate_run`: an agent's seeded, timed evaluation and its per-seed record (what
  :func:`course_il.evaluate.pooled` pools); :func:`evaluate_head` evaluates a head's seeded agent.
- :func:`train_gmm`: a Gaussian-mixture head (``GMMPolicy`` with ``gmm_log_prob`` and ``gmm_sample`` as
  plug-ins, notebook 02) trained with ``train_loop`` on the NLL of ``recipe.n_demos`` demonstrations; trained
  once per process for the same arguments.
- :func:`train_head`: a binned head (autoregressive or factorized, with ``discretize``, ``undiscretize``,
  ``ar_log_prob`` and ``ar_sample`` as plug-ins, notebook 03) trained with ``train_loop``; :func:`bins_sweep`
  trains and evaluates both against the number of bins.
- :func:`train_diffusion`: a diffusion head (notebook 04's schedule, loss and samplers) trained with
  ``train_loop`` on many-demonstrator demos.

PushT's heads (notebook 07) are in :mod:`course_il.pusht_heads`, evaluated by :func:`evaluate_run` too.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from course_il.decisions import HIGHWAY, OBSTACLE, DecisionStates, inconsistent_rate
from course_il.evaluate import EvalResult, eval_seed, evaluate, fork_sides
from course_il.train import TrainedPolicy

# ------------------------------------------------------------------ one seed's evaluation, every seed's loop


def evaluate_run(env: Any, agent: Any, seed: int, n_eval: int) -> tuple[dict, EvalResult]:
    """(record, result) of ``agent`` on ``n_eval`` seeded episodes of ``env`` (an id or an env) from
    ``eval_seed(seed)``, in lockstep, its trajectories kept.

    The record is plain data: ``seed``, ``successes``, ``episodes``, ``modes`` and ``end_reasons`` (episodes
    per mode and per end reason), ``ms_per_action`` (wall clock per action of the whole evaluation) and, on
    ObstacleAvoid, ``sides`` (its forks passed on each side, :func:`course_il.evaluate.fork_sides`)."""
    t0 = time.perf_counter()
    res = evaluate(env, agent, n_episodes=n_eval, seed=eval_seed(seed), keep_trajectories=True)
    steps = sum(len(t) for t in res.trajectories)
    run = {"seed": seed, "successes": res.n_success, "episodes": res.n_episodes, "modes": dict(res.mode_counts),
           "end_reasons": dict(res.end_reasons), "ms_per_action": 1000 * (time.perf_counter() - t0) / max(1, steps)}
    if any("fork_sides" in (t.final_info or {}) for t in res.trajectories):
        run["sides"] = fork_sides(res.trajectories)
    return run, res


def evaluate_head(env_id: str, policy, recipe, seed: int, **act_kwargs):
    """(EvalResult with trajectories, ms per action) of a policy head's seeded agent
    (``TorchAgent(policy, seed=seed, **act_kwargs)``) on ``recipe.n_eval`` episodes."""
    from course_il.policies import TorchAgent

    run, res = evaluate_run(env_id, TorchAgent(policy, seed=seed, **act_kwargs), seed, recipe.n_eval)
    return res, run["ms_per_action"]


@dataclass
class HeadRuns:
    """What :func:`train_and_evaluate` measured: per agent the per-seed records, and per seed the trained
    policy and each agent's evaluation (with its episodes, for the figures)."""

    records: dict[str, list[dict]] = field(default_factory=dict)
    """agent name -> one record per training seed it ran on (:func:`evaluate_run`, plus ``train_s`` and
    ``final_loss``): what :func:`course_il.evaluate.pooled` pools"""
    trained: dict[int, TrainedPolicy] = field(default_factory=dict)
    """training seed -> the trained policy (``policy``, ``demos``, ``losses``, ``seconds``)"""
    results: dict[str, dict[int, EvalResult]] = field(default_factory=dict)
    """agent name -> training seed -> its evaluation"""

    def runs(self, agent: str = "") -> list[dict]:
        """The per-seed records of one agent (the only one by default)."""
        return self.records[agent]

    def result(self, seed: int, agent: str = "") -> EvalResult:
        """One seed's evaluation of one agent (the only one by default), with its trajectories."""
        return self.results[agent][seed]


def train_and_evaluate(env_id: str, train: Callable[[int], TrainedPolicy], seeds: Sequence[int], n_eval: int,
                       agents: Mapping[str, dict] | Callable[[int], Mapping[str, dict]] | None = None, *,
                       label: str | None = None) -> HeadRuns:
    """Train one policy per training seed and evaluate its agents: the experiments' one loop.

    ``train(seed)`` trains a head (its demonstrations, weights and minibatches all from ``seed``);
    ``agents``: name -> the keywords of its ``TorchAgent(policy, seed=seed, **keywords)`` (a sampler, a
    temperature), or a function of the seed giving them (some agents on the first seed only); default one
    agent, named "". Each agent plays ``n_eval`` episodes from ``eval_seed(seed)`` (:func:`evaluate_run`);
    its record adds ``train_s`` (the training's seconds) and ``final_loss`` (the mean of the last 50 losses).
    ``label`` prints one line per seed.
    """
    from course_il.policies import TorchAgent

    out = HeadRuns()
    for seed in seeds:
        trained = train(seed)
        out.trained[seed] = trained
        chosen = agents(seed) if callable(agents) else agents if agents is not None else {"": {}}
        for name, kwargs in chosen.items():
            run, res = evaluate_run(env_id, TorchAgent(trained.policy, seed=seed, **kwargs), seed, n_eval)
            run["train_s"] = trained.seconds
            if trained.losses:
                run["final_loss"] = float(np.mean(trained.losses[-50:]))
            out.records.setdefault(name, []).append(run)
            out.results.setdefault(name, {})[seed] = res
        if label is not None:
            rates = ", ".join(f"{name + ' ' if name else ''}{100 * out.records[name][-1]['successes'] / n_eval:.0f}%"
                              for name in chosen)
            print(f"  {label} seed {seed}: {rates} success (trained {trained.seconds:.0f} s)", flush=True)
    return out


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
            _, res = evaluate_run(env_id, binned_agent(policy, seed=seed, temperature=r.temperature), seed,
                                  n_eval or r.n_eval)
            row = {"n_bins": n_bins, "head": kind, "success": res.success_rate, "train_s": seconds}
            if ds is not None:
                row["inconsistent"] = inconsistent_rate(policy, ds, temperature=r.temperature)["rate"]
            rows.append(row)
    return rows


# ------------------------------------------------------------------ diffusion (notebook 04)


def train_diffusion(ex: Any, env_id: str, seed: int, recipe, mix: str = "many") -> TrainedPolicy:
    """One seeded diffusion head (``ex``: notebook 04's functions) trained with the kit's ``train_loop`` on
    ``recipe.n_demos`` demonstrations of ``mix``, its actions standardised to theirs."""
    from course_il.data import collect_demos
    from course_il.experts import mixes
    from course_il.policies.diffusion import diffusion_bc_loss, make_policy
    from course_il.train import train_loop

    demos = collect_demos(env_id, mixes(env_id)[mix], recipe.n_demos, seed=seed, progress=False)
    policy = make_policy(ex, demos.obs.shape[1], demos.act.shape[1], recipe, seed=seed)
    policy.normalize_to(demos.tensors()[1])
    t0 = time.perf_counter()
    losses = train_loop(policy, diffusion_bc_loss, demos, recipe.n_steps, recipe.batch_size, recipe.lr,
                        torch.Generator().manual_seed(seed), ema=recipe.ema)
    return TrainedPolicy(policy, demos, [float(v) for v in losses], time.perf_counter() - t0)


__all__ = ["ORDER", "HeadRuns", "bins_sweep", "evaluate_head", "evaluate_run", "make_head", "train_and_evaluate",
           "train_diffusion", "train_gmm", "train_head"]
