"""Gaussian-mixture heads (notebook 02): training time to the success threshold, and the cost of an action.

The GMM is trained with the full recipe (``course_il.policies.gmm.GMM_FULL``:
K=5, 128 units, 6000 Adam steps) on many-demonstrator ObstacleAvoid with the
reference exercise functions from ``solutions/``, then evaluated on seeded
episodes, sampling at the recipe's temperature and by the mean of the likeliest
component. Goal (issue 8): the GMM reaches 95 % success within 60 s of
training on one thread. ``train s`` is wall-clock seconds of the training loop
alone, so on a loaded machine it is longer than on an idle one.
"""

from __future__ import annotations

import time
from pathlib import Path

import torch

TITLE = "GMM head: training seconds to 95 % success on many-demonstrator ObstacleAvoid"
GOAL_SECONDS = 60.0
GOAL_SUCCESS = 0.95
ROOT = Path(__file__).resolve().parents[1]


def bench(seconds: float = 1.0, seed: int = 0, n_eval: int = 50) -> list[dict]:
    """One row per way of acting: training seconds, success, ms per action, and whether the goal is met."""
    from course_il.decisions import OBSTACLE
    from course_il.evaluate import fork_sides
    from course_il.exercises import load
    from course_il.policies.gmm import GMM_FULL
    from course_il.train_heads import evaluate_head, train_gmm

    torch.set_num_threads(1)
    ex = load(ROOT / "solutions" / "02_gaussian_mixtures.ipynb")
    recipe = GMM_FULL.replace(n_eval=n_eval)
    t0 = time.process_time()
    trained = train_gmm(OBSTACLE, "many", ex, recipe, seed)
    cpu_s = time.process_time() - t0
    rows = []
    for name, act in ((f"sample T={recipe.temperature:g}", {"mode": "sample", "temperature": recipe.temperature}),
                      ("mean of likeliest", {"mode": "mean_of_likeliest"})):
        res, ms = evaluate_head(OBSTACLE, trained.policy, recipe, seed, **act)
        sides = fork_sides(res.trajectories)
        rows.append({"acting": name, "K": recipe.n_components, "steps": recipe.n_steps,
                     "train s": round(trained.seconds, 1), "cpu s (collect+train)": round(cpu_s, 1),
                     "success": f"{100 * res.success_rate:.0f}%", "forks L/R": f"{sides['L']}/{sides['R']}",
                     "ms/action": round(ms, 3),
                     "met": trained.seconds <= GOAL_SECONDS and res.success_rate >= GOAL_SUCCESS})
    return rows


if __name__ == "__main__":
    from course_il.evaluate import format_table

    rows = bench()
    print(TITLE)
    print(format_table(rows, list(rows[0])))
