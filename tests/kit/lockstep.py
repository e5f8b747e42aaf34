"""Many seeded episodes stepped together, so an expert labels all of them in one batched call."""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np


def run_lockstep(make_env: Callable[[], gym.Env], policies: list[Callable[[np.ndarray], np.ndarray]],
                 seeds: list[int]) -> list[dict]:
    """One episode per (policy, seed); returns each episode's final info.

    A policy maps obs (B, O) -> actions (B, D); episodes whose policies are equal
    (the same function, or the same expert's bound ``label``) share one call per step.
    """
    envs = [make_env() for _ in seeds]
    obs = np.stack([env.reset(seed=int(seed))[0] for env, seed in zip(envs, seeds)])
    final: list[dict | None] = [None] * len(seeds)
    alive = list(range(len(seeds)))
    while alive:
        groups: dict[Callable, list[int]] = {}
        for i in alive:
            groups.setdefault(policies[i], []).append(i)
        for idx in groups.values():
            actions = policies[idx[0]](obs[idx])
            for i, action in zip(idx, actions):
                obs[i], _, terminated, truncated, info = envs[i].step(action)
                if terminated or truncated:
                    final[i] = info
        alive = [i for i in alive if final[i] is None]
    return final  # type: ignore[return-value]
