"""Interactive imitation: who drives, who labels, and what it costs.

The kit's support for notebook 06 (DAgger and expert intervention). The
algorithms themselves — ``dagger`` and ``hg_dagger`` — are the notebook's
exercises; they use these pieces, and the experiments in
``course_il.experiments.dagger`` take them as plug-ins.

* :func:`drive` plays one episode in which, at every step, either the learner
  or the expert acts: the expert with probability ``beta`` (DAgger's mixture
  ``π_i = β_i π* + (1 − β_i) π̂_i``), or whenever ``should_intervene(obs, info)``
  fires (HG-DAgger's safety driver). It records who drove each step
  (:class:`Drive`).
* :class:`LabelCounter` wraps an expert and counts the labels it is asked for:
  the budget of interactive imitation is the expert's time.
* :func:`make_dataset` builds a :class:`course_il.data.Dataset` from states and
  labels (DAgger's ``D_i``), to aggregate with ``Dataset.concat``.
* :class:`InteractiveResult` is what ``dagger`` and ``hg_dagger`` return.
* :func:`constant_beta` and :func:`decaying_beta` are β schedules.
* :func:`unsafe_state` is the safety driver's rule on the Highway (a ``should_intervene``).

Vocabulary: an *unsafe event* is a data-collection episode that ends in a
failure (lava in GridWorld; a collision, leaving the road or straddling a lane
line on the Highway) — what a safety driver is there to prevent.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from torch import nn

from course_il.data import Dataset
from course_il.recipe import FAST, FULL, Recipe
from course_il.rollout import Trajectory, _check_action, _info_value

ShouldIntervene = Callable[[np.ndarray, dict], bool]
"""``should_intervene(obs, info) -> bool``: the safety driver takes over while it returns True."""


def unsafe_state(obs: np.ndarray, info: dict) -> bool:
    """The safety driver's rule on the Highway: more than 0.8 m off the nearest lane centre, or less than 2 s to
    a collision with the car ahead in the same lane."""
    y, dx, dv = float(obs[0]) * 5.25, float(obs[3]) * 100.0, float(obs[4]) * 20.0
    off_centre = abs(y - 3.5 * round(y / 3.5)) > 0.8
    same_lane = abs(y) < 2.0 and dx > 0
    ttc = (dx - 4.5) / max(-dv, 1e-6) if dv < 0 else float("inf")
    return bool(off_centre or (same_lane and ttc < 2.0))


# ------------------------------------------------------------------ the budget


@dataclass(frozen=True)
class DaggerRecipe(Recipe):
    """The budget of notebooks 05 and 06 (GridWorld's lava corridor; Highway).

    The base fields are the behavior-cloning budget (``n_demos`` expert
    episodes, ``n_steps`` gradient steps, ...); these add the interactive part.
    """

    epsilon: float = 0.01
    """the learner's error rate: probability of a uniformly random action at each step"""
    horizons: tuple[int, ...] = (4, 8, 16, 32, 64)
    """the horizons T of the mistakes-against-T curve"""
    mistake_steps: int = 16_000
    """steps spent per horizon in expected_mistakes: n_episodes = mistake_steps // T (at least 100)"""
    n_rounds: int = 4
    """DAgger / HG-DAgger rounds after the initial behavior cloning"""
    episodes_per_round: int = 10
    """learner episodes rolled out (and labelled) per round"""
    round_steps: int = 300
    """gradient steps of the retraining after each round (the policy keeps its weights: a warm start)"""
    hw_demos: int = 2
    """Highway: demonstrations DAgger and HG-DAgger start from"""
    hw_bc_demos: tuple[int, ...] = (2, 5, 20)
    """Highway: the numbers of demonstrations behavior cloning is trained on (the "massive data" curve)"""
    hw_steps: int = 3000
    """Highway: gradient steps of behavior cloning (the BC recipe's: more than DAgger's rounds take in all)"""
    hw_round_steps: int = 500
    """Highway: gradient steps of each (warm-started) retraining of DAgger and HG-DAgger after a round (their
    first fit, on the demonstrations, is behavior cloning with ``hw_steps``)"""
    hw_round_lr: float = 3e-4
    """Highway: learning rate of those retrainings (a fresh Adam at 1e-3 jolts a policy that is already good)"""
    hw_episodes: int = 5
    """Highway: episodes per DAgger / HG-DAgger round"""
    hw_eval: int = 40
    """Highway: evaluation episodes per measured policy"""
    POSITIVE_INTS = ("mistake_steps", "n_rounds", "episodes_per_round", "round_steps", "hw_demos", "hw_steps",
                     "hw_round_steps", "hw_episodes", "hw_eval")

    def _validate(self) -> None:
        super()._validate()
        if isinstance(self.epsilon, bool) or not isinstance(self.epsilon, (int, float)) or not 0 <= self.epsilon <= 1:
            self._bad("epsilon", self.epsilon, "a probability in [0, 1]")
        if isinstance(self.hw_round_lr, bool) or not isinstance(self.hw_round_lr, (int, float)) or not self.hw_round_lr > 0:
            self._bad("hw_round_lr", self.hw_round_lr, "a number > 0")
        for name in ("horizons", "hw_bc_demos"):
            values = getattr(self, name)
            if not values or any(isinstance(t, bool) or not isinstance(t, int) or t < 1 for t in values):
                self._bad(name, values, "a non-empty tuple of integers >= 1")

    def n_mistake_episodes(self, horizon: int) -> int:
        return max(100, self.mistake_steps // int(horizon))


DAGGER_FULL = DaggerRecipe.from_recipe(FULL, n_demos=5, n_steps=400, batch_size=128, lr=3e-3, n_eval=200)
"""The full profile of notebooks 05 and 06 (``course-il reproduce``)."""

DAGGER_FAST = DaggerRecipe.from_recipe(FAST, n_demos=5, n_steps=300, batch_size=128, lr=3e-3, n_eval=100,
                                       horizons=(4, 8, 16, 32, 64), mistake_steps=6000, n_rounds=3,
                                       round_steps=200, hw_demos=2, hw_bc_demos=(2, 6), hw_steps=600,
                                       hw_round_steps=200, hw_episodes=4, hw_eval=12)
"""The fast profile (COURSE_IL_FAST=1)."""


DAGGER_DEFAULT = DAGGER_FULL.replace(name="default", train_seeds=(0, 1, 2))
"""The default profile (``course-il reproduce``, ``make demo``): the full budget on three seeds."""


def make_fit(loss_fn: Callable | None = None, n_steps: int = 300, batch_size: int = 128, lr: float = 3e-3,
             seed: int = 0) -> Callable[[nn.Module, Dataset], list[float]]:
    """A ``fit_fn(policy, dataset) -> losses`` for ``dagger``: the kit's :func:`course_il.train.train_loop`.

    ``loss_fn`` defaults to cross-entropy (discrete actions). Each call trains
    the policy further (a warm start) for ``n_steps`` minibatches, with a
    generator seeded by ``seed`` and the call's number, so a run repeats exactly.
    """
    import torch

    from course_il.policies.discrete import cross_entropy_loss
    from course_il.train import train_loop

    loss_fn = loss_fn or cross_entropy_loss
    calls = [0]

    def fit_fn(policy: nn.Module, dataset: Dataset) -> list[float]:
        generator = torch.Generator().manual_seed(int(seed) * 1000 + calls[0])
        calls[0] += 1
        return train_loop(policy, loss_fn, dataset, n_steps, batch_size, lr, generator)

    return fit_fn


def expert_demos(env: gym.Env, expert: Any, n_episodes: int, seed: int = 0) -> Dataset:
    """``n_episodes`` expert rollouts in ``env`` (any map or option; episode i from ``episode_seed(seed, i)``)."""
    from course_il.rollout import episode_seed, rollout

    trajs = [rollout(env, expert, episode_seed(seed, i)) for i in range(n_episodes)]
    env_id = env.spec.id if env.spec is not None else type(env.unwrapped).__name__
    return Dataset.from_trajectories(trajs, env_id, seed=seed, map_name=getattr(env.unwrapped, "map_name", None))


def labels_everywhere(env: gym.Env, expert: Any) -> Dataset:
    """GridWorld: every cell from which the goal can be reached (lava included), labelled by the expert.

    The dataset nobody has in practice — the expert asked about every state —
    and the limit DAgger approaches on the states the learner can reach.
    """
    u = env.unwrapped
    dist = expert.distance_map
    cells = np.argwhere(np.isfinite(dist) & (dist > 0))
    obs = u.cell_to_obs(cells)
    env_id = env.spec.id if env.spec is not None else type(u).__name__
    return make_dataset(obs, np.asarray(expert.label(obs), dtype=np.int64), env_id, map_name=u.map_name)


# ------------------------------------------------------------------ schedules


def constant_beta(beta: float) -> Callable[[int], float]:
    """β_i = ``beta`` in every round (0: the learner always drives, as in plain DAgger's later rounds)."""
    beta = _check_beta(beta)
    return lambda i: beta


def decaying_beta(p: float = 0.5) -> Callable[[int], float]:
    """β_i = ``p ** i``: the expert drives round 0, then less and less (Ross et al. 2011)."""
    _check_beta(p)
    return lambda i: float(p) ** int(i)


def _check_beta(beta: Any) -> float:
    if isinstance(beta, bool) or not isinstance(beta, (int, float, np.floating)) or not 0.0 <= float(beta) <= 1.0:
        raise ValueError(f"beta (the probability that the expert drives a step) must be in [0, 1], got {beta!r}")
    return float(beta)


# ------------------------------------------------------------------ the expert's budget


class LabelCounter:
    """An expert that counts what it is asked: ``label`` states and ``act`` (driving) steps.

    ``n_labels`` is the number of states labelled (a batch of B counts B),
    ``n_drives`` the number of steps it drove. Everything else is passed on to
    the wrapped expert (``style``, ``reset``, ...).
    """

    def __init__(self, expert: Any) -> None:
        self.expert = expert
        self.n_labels = 0
        self.n_drives = 0

    def __getattr__(self, name: str) -> Any:
        return getattr(self.__dict__["expert"], name)

    def reset(self, seed: int | None = None) -> None:
        if callable(getattr(self.expert, "reset", None)):
            self.expert.reset(seed)

    def label(self, obs: np.ndarray) -> Any:
        obs = np.asarray(obs)
        self.n_labels += 1 if obs.ndim == 1 else int(obs.shape[0])
        return self.expert.label(obs)

    def act(self, obs: np.ndarray) -> Any:
        self.n_drives += 1
        return self.expert.act(obs)


# ------------------------------------------------------------------ one interactive episode


@dataclass(eq=False)
class Drive:
    """One episode of :func:`drive`.

    Attributes:
        trajectory: the episode (``obs`` (T, O) are the states in which an action
            was taken, ``act`` the actions taken, by whoever drove).
        expert_drove: (T,) bool, True where the expert chose the action.
        n_interventions: how many times control passed to the expert (a run of
            expert steps counts once; an episode that starts with the expert
            driving counts one).
        failed: the episode ended in a failure (an unsafe event).
    """

    trajectory: Trajectory
    expert_drove: np.ndarray
    n_interventions: int
    failed: bool

    @property
    def n_expert_steps(self) -> int:
        return int(self.expert_drove.sum())


def _as_agent(learner: Any, seed: int) -> Any:
    if isinstance(learner, nn.Module):
        from course_il.policies import TorchAgent

        return TorchAgent(learner, seed=seed)
    if not callable(getattr(learner, "act", None)):
        raise TypeError(f"the learner must be a policy network or an agent with act(obs), got {type(learner).__name__}")
    return learner


def drive(
    env: gym.Env,
    learner: Any,
    expert: Any,
    seed: int,
    beta: float = 0.0,
    should_intervene: ShouldIntervene | None = None,
    max_steps: int | None = None,
) -> Drive:
    """Play one episode from ``env.reset(seed=seed)``; at each step the expert or the learner acts.

    The expert (``expert.act(obs)``) drives a step with probability ``beta``
    (one uniform draw per step from a generator seeded with ``seed``), and
    whenever ``should_intervene(obs, info)`` returns True for the current state;
    otherwise the learner does. ``learner``: a policy network (wrapped in
    ``TorchAgent(learner, seed=seed)``) or an agent with ``act(obs)``. The
    learner and the expert are ``reset(seed)`` first, if they can be.
    ``beta=1`` is an expert demonstration, ``beta=0`` without ``should_intervene``
    a plain learner rollout. ``max_steps`` stops the episode early
    (``end_reason="max_steps"``).
    """
    beta = _check_beta(beta)
    if should_intervene is not None and not callable(should_intervene):
        raise TypeError(f"should_intervene must be a function (obs, info) -> bool, got {type(should_intervene).__name__}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    agent = _as_agent(learner, int(seed))
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0xDA66E2]))
    obs, info = env.reset(seed=int(seed))
    for who in (agent, expert):
        if callable(getattr(who, "reset", None)):
            who.reset(int(seed))
    space = env.action_space
    obs_list, act_list, rew_list, drove = [], [], [], []
    pos_list = [np.asarray(_info_value(info, "agent_pos", env), dtype=np.float64).copy()]
    terminated = truncated = False
    end_reason = None
    while True:
        by_expert = bool(rng.random() < beta) if beta > 0 else False
        if should_intervene is not None and bool(should_intervene(obs, info)):
            by_expert = True
        action = _check_action(expert.act(obs) if by_expert else agent.act(obs), space)
        obs_list.append(np.array(obs, dtype=np.float32))
        act_list.append(action)
        drove.append(by_expert)
        obs, reward, terminated, truncated, info = env.step(action)
        rew_list.append(float(reward))
        pos_list.append(np.asarray(_info_value(info, "agent_pos", env), dtype=np.float64).copy())
        if terminated or truncated:
            end_reason = _info_value(info, "end_reason", env) or ("time_limit" if truncated else "terminated")
            break
        if max_steps is not None and len(act_list) >= max_steps:
            end_reason = "max_steps"
            break
    success = bool(_info_value(info, "success", env))
    if isinstance(space, gym.spaces.Discrete):
        act = np.asarray(act_list, dtype=np.int64)
    else:
        act = np.stack(act_list).astype(np.float32, copy=False)
    traj = Trajectory(obs=np.stack(obs_list), act=act, reward=np.asarray(rew_list), agent_pos=np.stack(pos_list),
                      success=success, end_reason=end_reason, mode=str(_info_value(info, "mode", env)), seed=int(seed),
                      style=None, final_obs=np.array(obs, dtype=np.float32), terminated=bool(terminated),
                      truncated=bool(truncated))
    expert_drove = np.asarray(drove, dtype=bool)
    switches = int(expert_drove[0]) + int(np.sum(expert_drove[1:] & ~expert_drove[:-1]))
    return Drive(traj, expert_drove, switches, failed=bool(terminated and not success))


# ------------------------------------------------------------------ data and results


def make_dataset(obs: np.ndarray, act: np.ndarray, env_id: str, episode_lengths: Sequence[int] | None = None,
                 **metadata: Any) -> Dataset:
    """A :class:`Dataset` of states obs (N, O) and labels act (N, D) float32 or (N,) int64.

    ``episode_lengths`` (summing to N) keeps episode boundaries; default: one
    episode. N = 0 is allowed (an empty dataset: nothing to add).
    """
    obs = np.asarray(obs, dtype=np.float32)
    act = np.asarray(act)
    act = act.astype(np.int64) if act.ndim == 1 else act.astype(np.float32)
    n = int(obs.shape[0])
    lengths = [n] if episode_lengths is None else [int(x) for x in episode_lengths if int(x) > 0]
    if sum(lengths) != n:
        raise ValueError(f"episode_lengths sum to {sum(lengths)}, but there are {n} states")
    ends = np.cumsum(lengths).astype(np.int64) if n else np.zeros(0, dtype=np.int64)
    return Dataset(obs, act, ends, {"env_id": env_id, **metadata})


@dataclass(eq=False)
class InteractiveResult:
    """What ``dagger`` and ``hg_dagger`` return.

    Attributes:
        policy: the trained learner (the policy passed in, trained in place).
        dataset: the aggregated dataset, demonstrations first.
        n_expert_labels: how many states the expert labelled during the rounds
            (the demonstrations not included).
        history: one dict per round, with at least ``round``, ``beta`` (DAgger),
            ``n_labels`` (labelled this round), ``dataset_size`` (after
            aggregating), ``n_unsafe`` (episodes of the round that failed) and,
            for HG-DAgger, ``n_interventions``.
    """

    policy: Any
    dataset: Dataset
    n_expert_labels: int
    history: list[dict] = field(default_factory=list)

    @property
    def n_unsafe(self) -> int:
        """Unsafe events over all rounds."""
        return int(sum(h.get("n_unsafe", 0) for h in self.history))

    @property
    def n_interventions(self) -> int:
        return int(sum(h.get("n_interventions", 0) for h in self.history))


__all__ = ["DAGGER_DEFAULT", "DAGGER_FAST", "DAGGER_FULL", "DaggerRecipe", "Drive", "InteractiveResult", "LabelCounter",
           "ShouldIntervene", "constant_beta", "decaying_beta", "drive", "expert_demos",
           "labels_everywhere", "make_dataset", "make_fit", "unsafe_state"]
