"""Scripted experts, one module per environment, and demonstrator mixtures.

``make_expert(env, style)`` builds the expert of an environment (the env, or its
id) for one named style; ``STYLES[env_id]`` lists the styles; ``MIXES[env_id]``
names the demonstrator mixes the lecture uses ("one" and "many" demonstrators).
"""

from __future__ import annotations

import importlib

import gymnasium as gym

from course_il.experts.base import Demonstrators, Expert

# env id -> (module, class) of its expert
_EXPERTS = {
    "course_il/GridWorld-v0": ("course_il.experts.gridworld", "GridWorldExpert"),
    "course_il/ObstacleAvoid-v0": ("course_il.experts.obstacle", "ObstacleAvoidExpert"),
    "course_il/Highway-v0": ("course_il.experts.highway", "HighwayExpert"),
}


def _resolve(env_id: str) -> str:
    from course_il.rollout import resolve_env_id  # short names: "GridWorld" -> "course_il/GridWorld-v0"

    try:
        return resolve_env_id(env_id)
    except ValueError:
        return env_id


def expert_class(env_id: str) -> type:
    env_id = _resolve(env_id)
    if env_id not in _EXPERTS:
        raise ValueError(f"no scripted expert for {env_id!r}; known: {', '.join(_EXPERTS)}")
    module, name = _EXPERTS[env_id]
    return getattr(importlib.import_module(module), name)


def styles(env_id: str) -> tuple[str, ...]:
    """The named demonstrator styles of an environment's expert."""
    return tuple(expert_class(env_id).STYLES)


def mixes(env_id: str) -> dict[str, Demonstrators]:
    """The demonstrator mixes of the lecture for this env, e.g. {'one': ..., 'many': ...}."""
    return {name: Demonstrators(dict(w)) for name, w in expert_class(env_id).MIXES.items()}


def make_expert(env: gym.Env | str, style: str, **kwargs) -> Expert:
    """The scripted expert of ``env`` (an env or its id) playing ``style``."""
    if isinstance(env, str):
        env = gym.make(_resolve(env))
    env_id = env.spec.id if env.spec is not None else None
    cls = expert_class(env_id)
    if style not in cls.STYLES:
        raise ValueError(f"{env_id} has no demonstrator style {style!r}; styles: {', '.join(cls.STYLES)}")
    return cls(env.unwrapped, style, **kwargs)


__all__ = ["Demonstrators", "Expert", "expert_class", "make_expert", "mixes", "styles"]
