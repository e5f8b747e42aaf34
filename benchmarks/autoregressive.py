"""Binned heads (notebook 03): training time to the success threshold, and the cost of an action.

Each head (factorized, autoregressive) is trained with the full binned recipe
(``course_il.policies.autoregressive.BINNED_FULL``) on many-demonstrator
ObstacleAvoid with the reference exercise functions from ``solutions/``, then
evaluated on seeded episodes at the recipe's acting temperature. Goal (issue 9):
each head reaches 90 % success within 60 s of training on one thread. The
autoregressive head pays one network call per action dimension when it acts;
``ms/action`` shows it (batched evaluation, so per action of one episode).
"""

from __future__ import annotations

import time
from pathlib import Path

import torch

TITLE = "binned heads: training seconds to 90 % success on many-demonstrator ObstacleAvoid"
GOAL_SECONDS = 60.0
GOAL_SUCCESS = 0.90
ROOT = Path(__file__).resolve().parents[1]


def bench(seconds: float = 1.0, seed: int = 0, n_eval: int = 50) -> list[dict]:
    """One row per head: training seconds, success, ms per action, and whether the goal is met."""
    from course_il.data import collect_demos
    from course_il.decisions import OBSTACLE
    from course_il.evaluate import evaluate
    from course_il.exercises import load
    from course_il.experts import mixes
    from course_il.policies.autoregressive import BINNED_FULL, binned_agent
    from course_il.train_heads import train_head

    torch.set_num_threads(1)
    ex = load(ROOT / "solutions" / "03_autoregressive.ipynb")
    recipe = BINNED_FULL
    demos = collect_demos(OBSTACLE, mixes(OBSTACLE)["many"], recipe.n_demos, seed=seed, progress=False)
    rows = []
    for kind in ("factorized", "autoregressive"):
        policy, _, train_s = train_head(kind, OBSTACLE, demos, recipe, seed, ex)
        t0 = time.perf_counter()
        res = evaluate(OBSTACLE, binned_agent(policy, seed=seed, temperature=recipe.temperature), n_episodes=n_eval,
                       seed=100_000 + seed, keep_trajectories=True)
        steps = sum(len(t) for t in res.trajectories)
        rows.append({"head": kind, "bins": recipe.n_bins, "steps": recipe.n_steps, "train s": round(train_s, 1),
                     "success": f"{100 * res.success_rate:.0f}%",
                     "ms/action": round(1000 * (time.perf_counter() - t0) / max(1, steps), 3),
                     "met": train_s <= GOAL_SECONDS and res.success_rate >= GOAL_SUCCESS})
    return rows


if __name__ == "__main__":
    from course_il.evaluate import format_table

    rows = bench()
    print(TITLE)
    print(format_table(rows, list(rows[0])))
