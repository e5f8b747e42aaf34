"""Run one episode of an agent in an environment and keep what happened.

An *agent* is anything with ``act(obs) -> action`` and, optionally,
``reset(seed)``: the scripted experts, ``course_il.policies.TorchAgent``, or a
plain function wrapped in :class:`FnAgent`. :func:`rollout` plays one seeded
episode and returns a :class:`Trajectory`: the observations the agent saw, the
actions it chose, the rewards, the agent's positions (for plots) and how the
episode ended (``success``, ``end_reason``, ``mode`` from the env's ``info``).

Seeds: run ``i`` of a batch of episodes started from ``seed`` uses the env seed
:func:`episode_seed` ``(seed, i)``, a hash of both, so that batches with
neighbouring seeds (0, 1, 2 ...) share no episode. Data collection and
evaluation both use it.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np

# ------------------------------------------------------------------ environments

from course_il.envs import ENV_IDS, short_name  # noqa: E402  (the one list of env ids)

SHORT_NAMES = {short_name(env_id): env_id for env_id in ENV_IDS}  # "gridworld" -> "course_il/GridWorld-v0"


def resolve_env_id(name: str) -> str:
    """The full gymnasium id for ``name``: a short name (``"GridWorld"``, any
    case), ``"GridWorld-v0"``, or any registered id (returned unchanged)."""
    import course_il  # noqa: F401  (registers the kit's environments)

    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"an environment name must be a non-empty string, got {name!r}")
    name = name.strip()
    if name in gym.registry:
        return name
    key = name.lower().removeprefix("course_il/").removesuffix("-v0")
    if key in SHORT_NAMES:
        return SHORT_NAMES[key]
    known = ", ".join(full.split("/")[1].removesuffix("-v0") for full in SHORT_NAMES.values())
    raise ValueError(f"unknown environment {name!r}: choose one of {known} (or a full id like {SHORT_NAMES['gridworld']!r})")


def env_modes(env: gym.Env) -> tuple[str, ...]:
    """The values ``info["mode"]`` can take: the env class's ``MODES``, or () if it declares none."""
    return tuple(getattr(type(env.unwrapped), "MODES", ()))


def episode_seed(seed: int, index: int) -> int:
    """The env seed of episode ``index`` in a batch started from ``seed`` (a
    32-bit hash of both: batches with seeds 0 and 1 share no episode)."""
    for what, v in (("seed", seed), ("episode index", index)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise ValueError(f"{what} must be an integer >= 0, got {v!r}")
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1)[0])


# ------------------------------------------------------------------ agents


@runtime_checkable
class Agent(Protocol):
    """Anything that acts: ``act(obs (O,)) -> action``; ``reset(seed)`` is optional."""

    def act(self, obs: np.ndarray) -> Any: ...


class FnAgent:
    """Wrap a plain function ``obs (O,) -> action`` as an agent (``reset`` does nothing)."""

    def __init__(self, fn: Callable[[np.ndarray], Any], name: str | None = None) -> None:
        if not callable(fn):
            raise TypeError(f"FnAgent needs a function obs -> action, got {type(fn).__name__}")
        self.fn = fn
        self.name = name or getattr(fn, "__name__", "fn")

    def reset(self, seed: int | None = None) -> None:
        pass

    def act(self, obs: np.ndarray) -> Any:
        return self.fn(obs)

    def __repr__(self) -> str:
        return f"FnAgent({self.name})"


class RandomAgent:
    """Uniformly random actions from ``action_space``, reseeded by ``reset(seed)``."""

    def __init__(self, action_space: gym.Space, seed: int | None = None) -> None:
        # a copy, so that seeding it leaves the env's own action_space alone
        self.action_space = copy.deepcopy(action_space)
        self.action_space.seed(seed)

    def reset(self, seed: int | None = None) -> None:
        # a stream of its own, so the actions do not repeat the env's draws for the same seed
        self.action_space.seed(None if seed is None else episode_seed(seed, 1))

    def act(self, obs: np.ndarray) -> Any:
        return self.action_space.sample()


# ------------------------------------------------------------------ trajectories


@dataclass(eq=False)
class Trajectory:
    """One episode.

    Attributes:
        obs: (T, O) float32, the observations at which the actions were taken.
        act: (T, D) float32, or (T,) int64 for a discrete action space; the
            actions as the agent chose them (the env clips out-of-range ones).
        reward: (T,) float64.
        agent_pos: (T+1, 2) float64, the agent's position after reset and after
            each step, in the world units of ``env.unwrapped.draw``.
        success: the goal was reached.
        end_reason: ``info["end_reason"]`` at the end (``"goal"``, ``"collision"``,
            ``"time_limit"`` ...), or ``"max_steps"`` when ``rollout`` stopped it early.
        mode: ``info["mode"]`` at the end: which way the episode went.
        seed: the env seed of the episode.
        style: the demonstrator style, if an expert played it.
        final_obs: (O,) float32, the observation after the last step.
        terminated / truncated: as returned by the last ``env.step``.
        frames: the rendered frames (T+1 of (H, W, 3) uint8) if asked for.
        final_info: the env's ``info`` after the last step (e.g. ObstacleAvoid's
            ``fork_sides``, the side taken at each fork).
    """

    obs: np.ndarray
    act: np.ndarray
    reward: np.ndarray
    agent_pos: np.ndarray
    success: bool
    end_reason: str | None
    mode: str
    seed: int
    style: str | None = None
    final_obs: np.ndarray | None = None
    terminated: bool = False
    truncated: bool = False
    frames: list[np.ndarray] | None = field(default=None, repr=False)
    final_info: dict | None = field(default=None, repr=False)

    def __len__(self) -> int:
        return int(self.obs.shape[0])

    @property
    def episode_return(self) -> float:
        """The sum of the rewards."""
        return float(self.reward.sum())

    def __repr__(self) -> str:
        return (
            f"Trajectory(T={len(self)}, success={self.success}, end_reason={self.end_reason!r}, "
            f"mode={self.mode!r}, seed={self.seed}, style={self.style!r})"
        )


def _info_value(info: dict, key: str, env: gym.Env) -> Any:
    if key not in info:
        name = env.spec.id if env.spec is not None else type(env.unwrapped).__name__
        raise KeyError(
            f"{name} did not put {key!r} in its info dict; every course_il env reports "
            "success, end_reason, mode and agent_pos (see docs/architecture.md)"
        )
    return info[key]


def _check_action(action: Any, space: gym.Space) -> np.ndarray | int:
    """The agent's action as the env expects it, or a ValueError that says what is wrong."""
    if hasattr(action, "detach"):  # a torch tensor
        action = action.detach().cpu().numpy()
    a = np.asarray(action)
    if isinstance(space, gym.spaces.Discrete):
        if a.size != 1 or not (np.issubdtype(a.dtype, np.integer)) or a.dtype == np.bool_:
            raise ValueError(
                f"the agent returned {action!r} (dtype {a.dtype}, shape {a.shape}); this env's actions "
                f"are single integers in 0..{space.n - 1}"
            )
        return int(a.reshape(()))
    if isinstance(space, gym.spaces.Box):
        if a.shape != space.shape:
            hint = " (drop the batch dimension?)" if a.shape == (1, *space.shape) else ""
            raise ValueError(f"the agent returned an action of shape {a.shape}; this env expects shape {space.shape}{hint}")
        return a.astype(np.float32, copy=True)
    return action


class _Recorder:
    """What one episode saw and did, turned into a :class:`Trajectory` at its end."""

    def __init__(self, env: gym.Env, seed: int, info: dict, style: str | None, render: bool) -> None:
        self.env, self.seed, self.style = env, int(seed), style
        self.obs: list[np.ndarray] = []
        self.act: list[Any] = []
        self.rew: list[float] = []
        self.pos = [np.asarray(_info_value(info, "agent_pos", env), dtype=np.float64).copy()]
        self.frames = [env.render()] if render else None

    def step(self, obs: np.ndarray, action: Any) -> tuple[np.ndarray, bool, bool, dict]:
        """Step the env with the (checked) action; returns (next obs, terminated, truncated, info)."""
        self.obs.append(np.array(obs, dtype=np.float32))  # a copy: envs may reuse their obs buffer
        self.act.append(action)
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.rew.append(float(reward))
        self.pos.append(np.asarray(_info_value(info, "agent_pos", self.env), dtype=np.float64).copy())
        if self.frames is not None:
            self.frames.append(self.env.render())
        return obs, bool(terminated), bool(truncated), info

    def finish(self, final_obs: np.ndarray, info: dict, terminated: bool, truncated: bool,
               end_reason: str | None) -> Trajectory:
        env = self.env
        if end_reason is None:
            end_reason = _info_value(info, "end_reason", env)
            if end_reason is None:
                # the TimeLimit wrapper cut the episode before the env's own horizon
                end_reason = "time_limit" if truncated else "terminated"
        if isinstance(env.action_space, gym.spaces.Discrete):
            act = np.asarray(self.act, dtype=np.int64)
        else:
            act = np.stack(self.act).astype(np.float32, copy=False)
        return Trajectory(
            obs=np.stack(self.obs),
            act=act,
            reward=np.asarray(self.rew, dtype=np.float64),
            agent_pos=np.stack(self.pos),
            success=bool(_info_value(info, "success", env)),
            end_reason=end_reason,
            mode=str(_info_value(info, "mode", env)),
            seed=self.seed,
            style=self.style,
            final_obs=np.array(final_obs, dtype=np.float32),
            terminated=bool(terminated),
            truncated=bool(truncated),
            frames=self.frames,
            final_info=dict(info),
        )


def _check_seed(seed: Any) -> None:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0 (the episode's env seed), got {seed!r}")


def _check_max_steps(max_steps: Any) -> None:
    if max_steps is not None and (isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1):
        raise ValueError(f"max_steps must be an integer >= 1 or None, got {max_steps!r}")


def rollout(
    env: gym.Env,
    agent: Any,
    seed: int,
    max_steps: int | None = None,
    render: bool = False,
    style: str | None = None,
) -> Trajectory:
    """Play one episode of ``agent`` in ``env`` from ``env.reset(seed=seed)``.

    ``agent.reset(seed)`` (if the agent has it) is called with the same seed
    before its first ``act``. The episode ends when the env terminates or
    truncates (its own time limit), or after ``max_steps`` steps
    (``end_reason="max_steps"``). ``render=True`` keeps ``env.render()`` after
    the reset and after every step in ``Trajectory.frames`` (the env must have
    ``render_mode="rgb_array"``). ``style`` defaults to ``agent.style`` if any.
    """
    _check_seed(seed)
    _check_max_steps(max_steps)
    if render and env.render_mode != "rgb_array":
        raise ValueError(f"rendering needs an env made with render_mode='rgb_array', this one has {env.render_mode!r}")
    if not callable(getattr(agent, "act", None)):
        raise TypeError(f"an agent needs an act(obs) method, got {type(agent).__name__}; wrap a function with FnAgent(fn)")

    obs, info = env.reset(seed=int(seed))
    if callable(getattr(agent, "reset", None)):
        agent.reset(int(seed))
    rec = _Recorder(env, seed, info, style if style is not None else getattr(agent, "style", None), render)
    while True:
        obs, terminated, truncated, info = rec.step(obs, _check_action(agent.act(obs), env.action_space))
        if terminated or truncated:
            return rec.finish(obs, info, terminated, truncated, None)
        if max_steps is not None and len(rec.act) >= max_steps:
            return rec.finish(obs, info, terminated, truncated, "max_steps")


def rollout_batch(
    make_env: Callable[[], gym.Env],
    agent: Any,
    seeds: list[int],
    max_steps: int | None = None,
    agent_seed: int | None = None,
) -> list[Trajectory]:
    """Play one episode per seed in lockstep: one ``agent.act_batch`` call per step for all live episodes.

    ``make_env()`` makes one env per episode; episode ``i`` starts from
    ``reset(seed=seeds[i])``. The agent is reset once with ``agent_seed``
    (default ``seeds[0]``) before the first step, so a stochastic agent's
    generator and hence the whole batch is reproducible. Each step the live
    episodes' observations are stacked, in episode order, into one (B, O)
    array; an agent with ``wants_episode_ids = True`` gets ``act_batch(obs,
    episode_ids)`` with the indices of those episodes (agents that keep
    per-episode state, e.g. action chunks). For a deterministic agent the
    trajectories equal those of :func:`rollout` episode by episode.
    """
    if not callable(getattr(agent, "act_batch", None)):
        raise TypeError(f"a batched rollout needs an agent with act_batch(obs (B, O)), got {type(agent).__name__}")
    seeds = [int(s) for s in seeds]
    for s in seeds:
        _check_seed(s)
    _check_max_steps(max_steps)
    if not seeds:
        return []
    envs = [make_env() for _ in seeds]
    try:
        if callable(getattr(agent, "reset", None)):
            agent.reset(int(seeds[0] if agent_seed is None else agent_seed))
        wants_ids = bool(getattr(agent, "wants_episode_ids", False))
        style = getattr(agent, "style", None)
        obs: list[np.ndarray] = []
        recs: list[_Recorder] = []
        for env, s in zip(envs, seeds):
            o, info = env.reset(seed=s)
            obs.append(o)
            recs.append(_Recorder(env, s, info, style, False))
        done: list[Trajectory | None] = [None] * len(seeds)
        live = list(range(len(seeds)))
        space = envs[0].action_space
        while live:
            batch = np.stack([np.asarray(obs[i], dtype=np.float32) for i in live])
            ids = np.asarray(live, dtype=np.int64)
            actions = agent.act_batch(batch, ids) if wants_ids else agent.act_batch(batch)
            if len(actions) != len(live):
                raise ValueError(f"act_batch returned {len(actions)} actions for {len(live)} observations")
            still = []
            for i, a in zip(live, actions):
                o, terminated, truncated, info = recs[i].step(obs[i], _check_action(a, space))
                obs[i] = o
                if terminated or truncated:
                    done[i] = recs[i].finish(o, info, terminated, truncated, None)
                elif max_steps is not None and len(recs[i].act) >= max_steps:
                    done[i] = recs[i].finish(o, info, terminated, truncated, "max_steps")
                else:
                    still.append(i)
            live = still
    finally:
        for env in envs:
            env.close()
    return done  # type: ignore[return-value]


__all__ = [
    "Agent",
    "FnAgent",
    "RandomAgent",
    "Trajectory",
    "env_modes",
    "episode_seed",
    "resolve_env_id",
    "rollout",
    "rollout_batch",
]
