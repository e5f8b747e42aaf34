"""Batched against sequential evaluation (issue 6): 100 ObstacleAvoid episodes of the MLP policy.

The same trained policy is evaluated twice in one run: one episode after
another (``batched=False``, one network call per step of each episode) and in
lockstep (one ``act_batch`` call per step for all live episodes). Both give the
same trajectories bit for bit (``tests/kit/test_evaluate.py``); the ratio of the
two times is what a head that costs many network passes per action gains.
"unpadded" is the sequential path with one row per network call, as it was
before batching (the default agent pads a deterministic network's batches to
64 rows so that batched and sequential rollouts agree bit for bit).
Goal: >= 5x. On a loaded machine the times swing; run it alone.
"""

from __future__ import annotations

import time

import numpy as np
import torch

TITLE = "evaluation: 100 ObstacleAvoid episodes of an MLP policy, sequential vs batched"
GOAL = 5.0


def bench(seconds: float = 1.0, n_episodes: int = 100) -> list[dict]:
    from course_il.evaluate import evaluate
    from course_il.policies import TorchAgent
    from course_il.recipe import FAST
    from course_il.train import train_bc, train_loop

    torch.set_num_threads(1)
    env = "course_il/ObstacleAvoid-v0"

    def mse(policy, obs, act):
        return ((policy(obs) - act) ** 2).sum(-1).mean()

    rows = []
    for hidden in (64, 256):
        trained = train_bc(env, "one", train_loop, mse, FAST.replace(n_demos=20, n_steps=800, hidden=hidden), seed=0)
        times = {}
        results = {}
        # "unpadded": one row per network call, as before batching; the padded agent (the default) pays
        # a little per call for bit-for-bit equal batched and sequential rollouts
        for key, batched, pad in (("unpadded", False, 1), (False, False, 64), (True, True, 64)):
            agent = TorchAgent(trained.policy, pad_rows=pad)
            t0 = time.perf_counter()
            results[key] = evaluate(env, agent, n_episodes=n_episodes, seed=5, batched=batched)
            times[key] = time.perf_counter() - t0
        steps = results[True].mean_length * n_episodes
        ratio = times[False] / times[True]
        rows.append({"policy": f"MLP 2x{hidden}", "episodes": n_episodes, "env steps": int(steps),
                     "success": f"{100 * results[True].success_rate:.0f}%",
                     "sequential s": round(times[False], 2), "unpadded s": round(times["unpadded"], 2),
                     "batched s": round(times[True], 2),
                     "speed-up": f"{ratio:.1f}x", "vs unpadded": f"{times['unpadded'] / times[True]:.1f}x",
                     "goal": f">= {GOAL:g}x",
                     "met": "met" if ratio >= GOAL else "MISSED"})
        assert np.isclose(results[True].success_rate, results[False].success_rate)
    return rows
