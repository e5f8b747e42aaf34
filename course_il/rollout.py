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

SHORT_NAMES = {
    "gridworld": "course_il/GridWorld-v0",
    "obstacleavoid": "course_il/ObstacleAvoid-v0",
    "highway": "course_il/Highway-v0",
}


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
    """The values ``info["mode"]`` can take: the env class's ``MODES`` (or its
    module's), or () if it declares none."""
    import sys

    cls = type(env.unwrapped)
    modes = getattr(cls, "MODES", None)
    if modes is None:
        modes = getattr(sys.modules.get(cls.__module__), "MODES", ())
    return tuple(modes)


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
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0 (the episode's env seed), got {seed!r}")
    if max_steps is not None and (isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1):
        raise ValueError(f"max_steps must be an integer >= 1 or None, got {max_steps!r}")
    if render and env.render_mode != "rgb_array":
        raise ValueError(f"rendering needs an env made with render_mode='rgb_array', this one has {env.render_mode!r}")
    if not callable(getattr(agent, "act", None)):
        raise TypeError(f"an agent needs an act(obs) method, got {type(agent).__name__}; wrap a function with FnAgent(fn)")

    obs, info = env.reset(seed=int(seed))
    if callable(getattr(agent, "reset", None)):
        agent.reset(int(seed))
    if style is None:
        style = getattr(agent, "style", None)

    space = env.action_space
    obs_list: list[np.ndarray] = []
    act_list: list[Any] = []
    rew_list: list[float] = []
    pos_list = [np.asarray(_info_value(info, "agent_pos", env), dtype=np.float64).copy()]
    frames = [env.render()] if render else None
    terminated = truncated = False
    end_reason: str | None = None
    while True:
        action = _check_action(agent.act(obs), space)
        obs_list.append(np.array(obs, dtype=np.float32))  # a copy: envs may reuse their obs buffer
        act_list.append(action)
        obs, reward, terminated, truncated, info = env.step(action)
        rew_list.append(float(reward))
        pos_list.append(np.asarray(_info_value(info, "agent_pos", env), dtype=np.float64).copy())
        if frames is not None:
            frames.append(env.render())
        if terminated or truncated:
            end_reason = _info_value(info, "end_reason", env)
            if end_reason is None:
                # the TimeLimit wrapper cut the episode before the env's own horizon
                end_reason = "time_limit" if truncated else "terminated"
            break
        if max_steps is not None and len(act_list) >= max_steps:
            end_reason = "max_steps"
            break

    if isinstance(space, gym.spaces.Discrete):
        act = np.asarray(act_list, dtype=np.int64)
    else:
        act = np.stack(act_list).astype(np.float32, copy=False)
    return Trajectory(
        obs=np.stack(obs_list),
        act=act,
        reward=np.asarray(rew_list, dtype=np.float64),
        agent_pos=np.stack(pos_list),
        success=bool(_info_value(info, "success", env)),
        end_reason=end_reason,
        mode=str(_info_value(info, "mode", env)),
        seed=int(seed),
        style=style,
        final_obs=np.array(obs, dtype=np.float32),
        terminated=bool(terminated),
        truncated=bool(truncated),
        frames=frames,
    )


__all__ = [
    "Agent",
    "FnAgent",
    "RandomAgent",
    "Trajectory",
    "env_modes",
    "episode_seed",
    "resolve_env_id",
    "rollout",
]
