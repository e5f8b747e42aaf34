"""Scripted experts, one module per environment, and demonstrator mixtures.

``make_expert(env, style)`` builds the expert of an environment (its id, or the
env itself, bare or made by ``gym.make``) for one named style; the expert of each
env is named in ``course_il.envs.ENVS``. ``styles(env)`` lists the styles;
``mixes(env)`` names the demonstrator mixes the lecture uses ("one" and "many"
demonstrators).
"""

from __future__ import annotations

import importlib
from typing import Any

import gymnasium as gym

from course_il.envs import ENVS
from course_il.experts.base import Demonstrators, Expert


def _import(path: str) -> Any:
    module, _, name = path.partition(":")
    return getattr(importlib.import_module(module), name)


def _resolve(env_id: str) -> str:
    from course_il.rollout import resolve_env_id  # short names: "GridWorld" -> "course_il/GridWorld-v0"

    try:
        return resolve_env_id(env_id)
    except ValueError:
        return env_id


def _env_id_of(env: gym.Env) -> str | None:
    """The kit's id of an env instance, bare or wrapped: found from its class, so ``env.spec`` may be None."""
    cls = type(env.unwrapped)
    for env_id, entry in ENVS.items():
        module, _, name = entry.entry_point.partition(":")
        if cls.__module__ == module and cls.__qualname__ == name:
            return env_id
    return env.spec.id if env.spec is not None else None


def expert_class(env: gym.Env | str) -> type:
    """The scripted expert's class for an env id (or short name), or an env instance (bare or wrapped)."""
    env_id = _env_id_of(env) if isinstance(env, gym.Env) else _resolve(env)
    if env_id not in ENVS:
        raise ValueError(f"no scripted expert for {env_id!r}; known: {', '.join(ENVS)}")
    return _import(ENVS[env_id].expert)


def styles(env_id: gym.Env | str) -> tuple[str, ...]:
    """The named demonstrator styles of an environment's expert."""
    return tuple(expert_class(env_id).STYLES)


def mixes(env_id: gym.Env | str) -> dict[str, Demonstrators]:
    """The demonstrator mixes of the lecture for this env, e.g. {'one': ..., 'many': ...}."""
    return {name: Demonstrators(dict(w)) for name, w in expert_class(env_id).MIXES.items()}


def make_expert(env: gym.Env | str, style: str, **kwargs) -> Expert:
    """The scripted expert of ``env`` playing ``style``.

    ``env``: an env id or short name (a fresh env is made), or an env, bare
    (``HighwayEnv()``) or made by ``gym.make`` (wrappers are looked through).
    """
    if isinstance(env, str):
        env = gym.make(_resolve(env))
    cls = expert_class(env)
    if style not in cls.STYLES:
        raise ValueError(f"{type(env.unwrapped).__name__} has no demonstrator style {style!r}; "
                         f"styles: {', '.join(cls.STYLES)}")
    return cls(env.unwrapped, style, **kwargs)


__all__ = ["Demonstrators", "Expert", "expert_class", "make_expert", "mixes", "styles"]
