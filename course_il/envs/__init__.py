"""The kit's environments, registered with gymnasium on import.

Conventions shared by every environment (see docs/architecture.md):
float32 observations in [-1, 1], ``render_mode="rgb_array"`` without a display,
``info["success"]``, ``info["end_reason"]`` (None while running) and
``info["mode"]`` (which way the trajectory went so far, for any policy).
Every env class declares ``MODES``, ``END_REASONS`` and ``RESET_OPTIONS``, takes
its horizon as the constructor kwarg ``max_steps`` (default: the registered
``max_episode_steps``), checks ``reset(options=...)`` with
:func:`check_reset_options`, and without a render mode ``render()`` warns once
(:func:`warn_no_render_mode`) and returns None, as Gymnasium's own envs do.

``ENVS`` is the one list of the kit's environments: the registration,
``ENV_IDS``, the short names of :func:`course_il.rollout.resolve_env_id` and the
lookup of each env's scripted expert are all derived from it. This module
imports no env module, so env modules may import its helpers.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import register, registry


class EnvEntry(NamedTuple):
    entry_point: str  # "module:Class" of the env
    max_episode_steps: int  # the registered horizon (= the env's default max_steps)
    expert: str  # "module:Class" of its scripted expert


ENVS: dict[str, EnvEntry] = {
    "course_il/GridWorld-v0": EnvEntry("course_il.envs.gridworld:GridWorldEnv", 200,
                                       "course_il.experts.gridworld:GridWorldExpert"),
    "course_il/ObstacleAvoid-v0": EnvEntry("course_il.envs.obstacle:ObstacleAvoidEnv", 500,
                                           "course_il.experts.obstacle:ObstacleAvoidExpert"),
    "course_il/Highway-v0": EnvEntry("course_il.envs.highway:HighwayEnv", 400,
                                     "course_il.experts.highway:HighwayExpert"),
    "course_il/PushT-v0": EnvEntry("course_il.envs.pusht:PushTEnv", 300, "course_il.experts.pusht:PushTExpert"),
}

ENV_IDS = tuple(ENVS)


def short_name(env_id: str) -> str:
    """``"course_il/GridWorld-v0"`` -> ``"gridworld"`` (the key ``resolve_env_id`` accepts, any case)."""
    return env_id.split("/", 1)[-1].removesuffix("-v0").lower()


class ResetNeeded(gym.error.ResetNeeded, RuntimeError):
    """``render()`` before the first ``reset()``: the same error gym.make's order check raises."""


def warn_no_render_mode(env: gym.Env) -> None:
    """Gymnasium's behaviour for ``render()`` without a render mode: warn (once per env) and let it return None."""
    if getattr(env, "_warned_no_render_mode", False):
        return
    env._warned_no_render_mode = True  # type: ignore[attr-defined]
    name = env.spec.id if env.spec is not None else type(env).__name__
    gym.logger.warn(
        f"{type(env).__name__}.render() was called without a render mode and returns None; "
        f'make the env with render_mode="rgb_array", e.g. gym.make("{name}", render_mode="rgb_array")'
    )


def check_reset_options(env: gym.Env, options: Mapping[str, Any] | None) -> dict[str, Any]:
    """``reset(options=...)`` checked against ``type(env).RESET_OPTIONS``; returns a dict ({} for None).

    Raises ValueError for a non-dict or an unknown key, naming the accepted keys.
    """
    name = type(env).__name__
    accepted = tuple(getattr(type(env), "RESET_OPTIONS", ()))
    said = ", ".join(repr(k) for k in accepted) if accepted else "none (pass options=None)"
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ValueError(f"{name}.reset: options must be a dict or None, got {type(options).__name__}; accepted keys: {said}")
    unknown = [k for k in options if k not in accepted]
    if unknown:
        raise ValueError(f"{name}.reset: unknown option(s) {', '.join(repr(k) for k in unknown)}; accepted keys: {said}")
    return dict(options)


def check_max_steps(env_name: str, max_steps: Any) -> int:
    """The horizon kwarg: an int >= 1, else a ValueError that names it."""
    if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
        raise ValueError(f"{env_name}: max_steps (the horizon) must be an integer >= 1, got {max_steps!r}")
    return int(max_steps)


for _env_id, _entry in ENVS.items():
    if _env_id not in registry:
        register(id=_env_id, entry_point=_entry.entry_point, max_episode_steps=_entry.max_episode_steps)

__all__ = ["ENVS", "ENV_IDS", "EnvEntry", "ResetNeeded", "check_max_steps", "check_reset_options", "short_name",
           "warn_no_render_mode"]
