"""What the environments' tests share: many seeded episodes stepped together, so an expert labels all of them
in one batched call (``run_lockstep``); out-of-range actions clipped (``assert_clipped``); ``render`` by
Gymnasium's conventions (``assert_render_conventions``); and the calibration
every multimodal environment is built for, MSE behaviour cloning's success on one demonstrator and on many
(``mse_bc_success``)."""

from __future__ import annotations

from collections.abc import Callable

import warnings

import gymnasium as gym
import numpy as np
import pytest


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


def assert_clipped(make_env: Callable[[], gym.Env], outside: np.ndarray, inside: np.ndarray, seed: int = 1,
                   steps: int = 5) -> None:
    """Two episodes of the same seed, one stepped with ``outside`` (beyond the action box), the other with
    ``inside`` (its clipped value), see the same observations at every step."""
    a, b = make_env(), make_env()
    a.reset(seed=seed)
    b.reset(seed=seed)
    for _ in range(steps):
        np.testing.assert_array_equal(a.step(outside)[0], b.step(inside)[0])


def mse_bc_success(env_id: str, mix: str, recipe, n_episodes: int, seed: int = 0) -> float:
    """The success rate of MSE behaviour cloning on ``mixes(env_id)[mix]``: the kit's loop with ``recipe`` and
    training seed ``seed``, evaluated on ``n_episodes`` episodes from seed 50 000."""
    import torch

    from course_il.evaluate import evaluate
    from course_il.experts import mixes
    from course_il.policies import TorchAgent
    from course_il.train import train_bc, train_loop

    torch.set_num_threads(1)

    def mse(policy, obs, act):
        return ((policy(obs) - act) ** 2).sum(-1).mean()

    trained = train_bc(env_id, mixes(env_id)[mix], train_loop, mse, recipe, seed=seed)
    return evaluate(env_id, TorchAgent(trained.policy), n_episodes=n_episodes, seed=50_000).success_rate


def assert_render_conventions(bare: gym.Env, make_rendering: Callable[[], gym.Env], reset_says: str = "reset") -> None:
    """Gymnasium's conventions for ``render``: ``bare`` (no render mode) warns once, then not again, and returns
    None; a fresh ``make_rendering()`` (a render mode) raises ``ResetNeeded`` saying ``reset_says`` before reset."""
    with pytest.warns(UserWarning, match="render_mode"):
        assert bare.render() is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert bare.render() is None  # warned once only
    with pytest.raises(gym.error.ResetNeeded, match=reset_says):
        make_rendering().render()
