"""Diffusion policies (notebook 04): training time to the success threshold, and DDIM against DDPM speed.

The diffusion policy is trained with the full diffusion recipe
(``course_il.policies.diffusion.DIFFUSION_FULL``: eps-MLP 3 x 128, 12,000 Adam
steps, T = 100 cosine steps, actions standardised, x0 clipped while sampling) on
many-demonstrator ObstacleAvoid with the reference exercise functions from ``solutions/``, in
chunks of Adam steps; after each chunk it is evaluated (DDPM, seeded episodes)
until it reaches the threshold. Goals (issue 10): the threshold within 120 s of
training on one thread; DDIM with 10 steps samples >= 5x faster than DDPM with
100, measured side by side on the same trained network and the same episodes.
"""

from __future__ import annotations

import time
from pathlib import Path

import torch

TITLE = "diffusion: training seconds to the threshold on many-demonstrator ObstacleAvoid; DDIM-10 vs DDPM-100 speed"
GOAL_SECONDS = 120.0
THRESHOLD = 0.80
GOAL_SPEEDUP = 5.0
ROOT = Path(__file__).resolve().parents[1]


def bench(seconds: float = 1.0, seed: int = 0, n_eval: int = 20, budgets: tuple[int, ...] = (3000, 6000, 9000)) -> list[dict]:
    """Rows: training seconds to the threshold (DDPM), and ms per action of DDPM-100 against DDIM-10."""
    from course_il.data import collect_demos
    from course_il.evaluate import evaluate
    from course_il.exercises import load
    from course_il.experiments.diffusion import OBSTACLE
    from course_il.experts import mixes
    from course_il.policies import TorchAgent
    from course_il.policies.diffusion import DIFFUSION_FULL, diffusion_bc_loss, make_policy
    from course_il.train import train_loop

    torch.set_num_threads(1)
    ex = load(ROOT / "solutions" / "04_diffusion.ipynb")
    r = DIFFUSION_FULL
    demos = collect_demos(OBSTACLE, mixes(OBSTACLE)["many"], r.n_demos, seed=seed, progress=False)
    rows = []
    train_s, reached, rate, steps = 0.0, None, 0.0, 0
    policy = None
    for n_steps in budgets:
        # a fresh run for each budget: the learning rate decays over the whole run
        policy = make_policy(ex, demos.obs.shape[1], demos.act.shape[1], r.replace(n_steps=n_steps), seed=seed)
        policy.normalize_to(demos.tensors()[1])
        t0 = time.perf_counter()
        train_loop(policy, diffusion_bc_loss, demos, n_steps, r.batch_size, r.lr, torch.Generator().manual_seed(seed))
        train_s, steps = time.perf_counter() - t0, n_steps
        rate = evaluate(OBSTACLE, TorchAgent(policy, seed=seed, sampler="ddpm"), n_episodes=n_eval, seed=900_000).success_rate
        if rate >= THRESHOLD:
            reached = train_s
            break
    rows.append({"measure": f"training to {THRESHOLD:.0%} (DDPM, {n_eval} episodes)", "value":
                 f"{train_s:.0f} s, {steps} steps, {rate:.0%}", "goal": f"<= {GOAL_SECONDS:.0f} s",
                 "met": reached is not None and reached <= GOAL_SECONDS})
    ms = {}
    for name, kw in (("DDPM-100", {"sampler": "ddpm"}), ("DDIM-10", {"sampler": "ddim", "n_steps": 10})):
        t0 = time.perf_counter()
        res = evaluate(OBSTACLE, TorchAgent(policy, seed=seed, **kw), n_episodes=n_eval, seed=900_000)
        ms[name] = 1000 * (time.perf_counter() - t0) / (res.mean_length * res.n_episodes)
    speedup = ms["DDPM-100"] / ms["DDIM-10"]
    rows.append({"measure": "ms per action, DDPM-100 / DDIM-10 (batched)",
                 "value": f"{ms['DDPM-100']:.2f} / {ms['DDIM-10']:.2f} ms: {speedup:.1f}x", "goal": f">= {GOAL_SPEEDUP:.0f}x",
                 "met": speedup >= GOAL_SPEEDUP})
    return rows


if __name__ == "__main__":
    from course_il.evaluate import format_table

    out = bench()
    print(format_table(out, list(out[0])))
