"""Notebook 07's experiment: a diffusion policy on PushT, beside MSE and a Gaussian mixture, one step and chunks.

Every head is trained with the kit's ``train_loop`` on the same scripted
demonstrations (``PushTRecipe.n_demos`` episodes of the expert mix ``demos``,
half cw and half ccw by default, on keypoint observations, collected from the
training seed) and run through the
receding-horizon executor of notebook 07 (``ChunkedAgent`` with its
``receding_horizon_step``; one-step heads are chunks with To = Tp = Ta = 1),
its training pairs made by notebook 07's ``chunk_demos``:

* ``MSE``: an MLP regressing the action (notebook 01's ``mse_bc_loss``);
* ``GMM``: notebook 02's mixture head (``gmm_log_prob``, ``gmm_sample``), K components;
* ``diffusion``: notebook 04's diffusion head (its schedule, loss and DDIM sampler);
* ``diffusion, chunks``: the same head on (To, Tp, Ta) chunks.

The metric is PushT's: per episode the **maximum coverage** reached (coverage =
area of the T inside the goal pose / the goal's area), averaged over episodes;
also the final coverage and the success rate (coverage >= 0.95 within 300
steps). Means are pooled over every episode of every training seed, with a 95 %
normal interval; the per-seed means and the worst seed beside them.

Claim **C8-PushT**: the diffusion head (one step, DDIM) reaches a pooled mean
maximum coverage >= 0.70.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import torch

from course_il.policies.chunked import PushTRecipe
from course_il.reproduce import Claim, Context, counts, eval_seed, head_row, pooled

ENV_ID = "course_il/PushT-v0"
NOTEBOOK = "07_pusht"
DIFFUSION_NOTEBOOK = "04_diffusion"
GMM_NOTEBOOK = "02_gaussian_mixtures"
BC_NOTEBOOK = "01_behavior_cloning"
COVERAGE_GOAL = 0.70
HEADS = PushTRecipe.HEADS
"""every head the experiment knows; a recipe's ``heads`` picks which run, its ``first_seed_only`` which of them
run on its first training seed only (the full profile: the chunked head, about 2 of 7 CPU minutes per seed)"""
PUBLISHED = {"diffusion policy (state, CNN)": (0.95, 0.91), "LSTM-GMM (state)": (0.67, 0.61)}
"""Chi et al. (2023), PushT with state observations, max coverage: (best checkpoint, average of the last ten)"""

GOALS = {
    "C8-PushT": "on PushT (scripted demonstrations, keypoint observations) a diffusion policy reaches >= 0.70 mean "
                "maximum coverage over an episode, pooled over the training seeds with a 95 % interval; MSE, GMM and "
                "diffusion on action chunks measured beside it",
}


def make_env(render_mode: str | None = None):
    """PushT with keypoint observations (18 numbers: the agent's xy and the T's 8 corners)."""
    import gymnasium as gym

    return gym.make(ENV_ID, obs_type="keypoints", render_mode=render_mode)


class ExpertAgent:
    """The scripted expert as a batched agent (deterministic: ``reset`` does nothing)."""

    def __init__(self, style: str) -> None:
        from course_il.experts.pusht import PushTExpert

        self.expert = PushTExpert(make_env(), style)

    def reset(self, seed: int | None = None) -> None:
        pass

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        return self.expert.label(obs)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.expert.label(obs)


def collect(r, seed: int):
    """``r.n_demos`` expert episodes of the mix ``r.demos`` from the collection seed ``seed``: a ``Dataset``.

    Episode ``i`` starts from ``episode_seed(seed, i)``; the styles take consecutive blocks of episodes in
    proportion to their weights (half cw, then half ccw for "many"), each block played in lockstep.
    """
    from course_il.data import Dataset
    from course_il.experts import mixes
    from course_il.rollout import episode_seed, rollout_batch

    mix = mixes(ENV_ID)[r.demos]
    weights = dict(mix.weights)
    counts = np.floor(np.array(list(weights.values())) / sum(weights.values()) * r.n_demos).astype(int)
    counts[0] += r.n_demos - counts.sum()
    trajectories, first = [], 0
    for style, n in zip(weights, counts):
        seeds = [episode_seed(seed, i) for i in range(first, first + int(n))]
        for t in rollout_batch(make_env, ExpertAgent(style), seeds) if seeds else []:
            t.style = style
            trajectories.append(t)
        first += int(n)
    return Dataset.from_trajectories(trajectories, ENV_ID, mix, seed=seed)


def chunk_of(head: str, r) -> tuple[int, int, int]:
    """(To, Tp, Ta) of a head: one step, or the recipe's chunks."""
    return r.chunk if head.endswith("chunks") else (1, 1, 1)


def train_head(head: str, demos, r, seed: int, *, chunks: Any, diffusion: Any = None, gmm: Any = None,
               mse_loss: Any = None, progress: bool = False) -> tuple[Any, Any, list[float], float]:
    """(policy, agent, losses, training seconds) of one head on ``demos``.

    ``chunks``: notebook 07's functions (``chunk_demos``, ``receding_horizon_step``); ``diffusion``:
    notebook 04's (for the diffusion heads); ``gmm``: notebook 02's (for ``GMM``); ``mse_loss``:
    ``mse_bc_loss(policy, obs, act)`` (notebook 01's) for ``MSE``.
    """
    from course_il.policies.chunked import ChunkedAgent, chunk_dataset
    from course_il.train import train_loop

    to, tp, ta = chunk_of(head, r)
    data = chunk_dataset(demos, to, tp, chunk_fn=chunks.chunk_demos)
    x, y = data.tensors()
    generator = torch.Generator().manual_seed(seed)
    act_kwargs: dict[str, Any] = {}
    t0 = time.perf_counter()
    if head == "MSE":
        from course_il.policies.mlp import MLP

        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            policy = MLP(x.shape[1], y.shape[1], r.hidden, r.depth)
        losses = train_loop(policy, mse_loss, data, r.n_steps, r.batch_size, r.mse_lr, generator, progress=progress)
    elif head == "GMM":
        from course_il.policies.gmm import GMMPolicy, nll_loss

        policy = GMMPolicy(x.shape[1], y.shape[1], r.n_components, r.hidden, r.depth, log_prob_fn=gmm.gmm_log_prob,
                           sample_fn=gmm.gmm_sample, seed=seed)
        policy.init_means_from(y)
        losses = train_loop(policy, nll_loss, data, r.n_steps, r.batch_size, r.gmm_lr, generator, progress=progress)
    elif head.startswith("diffusion"):
        from course_il.policies.diffusion import diffusion_bc_loss, make_diffusion_policy

        policy = make_diffusion_policy(diffusion, x.shape[1], y.shape[1], r, seed=seed).normalize_to(y)
        losses = train_loop(policy, diffusion_bc_loss, data, r.n_steps, r.batch_size, r.lr, generator,
                            ema=r.ema, progress=progress)
        act_kwargs = {"sampler": "ddim", "n_steps": r.ddim_steps}
    else:
        raise ValueError(f"unknown head {head!r}; heads: {', '.join(HEADS)}")
    seconds = time.perf_counter() - t0
    agent = ChunkedAgent(policy, to, tp, ta, step_fn=chunks.receding_horizon_step, act_dim=y.shape[1] // tp,
                         seed=seed + 1, **act_kwargs)
    return policy, agent, [float(v) for v in losses], seconds


def coverage_run(agent: Any, seed: int, n_eval: int, *, keep: bool = False) -> dict:
    """Evaluate an agent on ``n_eval`` seeded episodes (batched): per-episode max and final coverage."""
    from course_il.evaluate import evaluate

    t0 = time.perf_counter()
    res = evaluate(make_env(), agent, n_episodes=n_eval, seed=eval_seed(seed), keep_trajectories=True)
    steps = sum(len(t) for t in res.trajectories)
    run = {"seed": seed, "max_coverage": [float(t.final_info["max_coverage"]) for t in res.trajectories],
           "final_coverage": [float(t.final_info["coverage"]) for t in res.trajectories],
           "successes": int(res.n_success), "episodes": int(res.n_episodes),
           "modes": {str(k): int(v) for k, v in res.mode_counts.items()},
           "ms_per_action": 1000 * (time.perf_counter() - t0) / max(1, steps),
           "plans_per_step": getattr(agent, "n_plans", 0) / max(1, steps)}
    if keep:
        run["result"] = res
    return run


def mean_ci(values: Any) -> tuple[float, float, float]:
    """(mean, low, high): the mean of coverages ``values`` with a 95 % normal interval (1.96 standard errors),
    clipped to [0, 1] where coverage lives."""
    v = np.asarray(values, dtype=np.float64)
    half = 1.96 * v.std(ddof=1) / np.sqrt(len(v)) if len(v) > 1 else float("nan")
    return float(v.mean()), float(max(0.0, v.mean() - half)), float(min(1.0, v.mean() + half))


def pooled_coverage(runs: list[dict]) -> dict:
    """Pool per-seed coverage runs: mean max coverage with its interval, final coverage, success, the worst seed."""
    from course_il.reproduce import rate

    values = [v for r in runs for v in r["max_coverage"]]
    mean, lo, hi = mean_ci(values)
    per_seed = [{"seed": int(r["seed"]), "mean": float(np.mean(r["max_coverage"]))} for r in runs]
    worst = min(per_seed, key=lambda s: s["mean"])
    success = rate(sum(r["successes"] for r in runs), sum(r["episodes"] for r in runs))
    return {"mean": mean, "ci95": [lo, hi], "episodes": len(values), "per_seed": per_seed,
            "worst_seed": worst["seed"], "worst_seed_mean": worst["mean"],
            "final_coverage": float(np.mean([v for r in runs for v in r["final_coverage"]])),
            "success": success["rate"], "success_ci95": success["ci95"],
            "train_s": float(np.mean([r["train_s"] for r in runs])),
            "ms_per_action": float(np.mean([r["ms_per_action"] for r in runs])),
            "plans_per_step": float(np.mean([r["plans_per_step"] for r in runs]))}


def fmt_cov(p: dict) -> str:
    return f"{p['mean']:.2f} [{p['ci95'][0]:.2f}, {p['ci95'][1]:.2f}]"


# ------------------------------------------------------------------ C8-PushT


def pusht_seed(ctx: Context, seed: int) -> dict:
    """One training seed of C8-PushT, as plain data: every head's coverage run on demonstrations collected
    from ``seed`` (``"runs"``: head -> run), and, on the recipe's first seed, the rollout GIFs
    (``"figures"``: their paths). A worker of ``course-il reproduce --jobs`` runs one seed
    (:data:`SHARDS`); :func:`pusht_heads` pools the seeds."""
    chunks = ctx.exercises(NOTEBOOK)
    diffusion = ctx.exercises(DIFFUSION_NOTEBOOK)
    gmm = ctx.exercises(GMM_NOTEBOOK)
    mse_loss = ctx.exercises(BC_NOTEBOOK).mse_bc_loss
    from course_il.exercises import require

    # an unfinished exercise stops this seed before a minute of collection, not after
    require(chunks.chunk_demos, chunks.receding_horizon_step, mse_loss, gmm.gmm_log_prob, gmm.gmm_sample,
            diffusion.cosine_beta_schedule, diffusion.diffusion_loss, diffusion.ddim_sample)
    r = ctx.recipe_for("pusht")
    t0 = time.perf_counter()
    demos = collect(r, seed)
    collect_s = time.perf_counter() - t0
    runs: dict[str, dict] = {}
    figures: list[str] = []
    for head in r.heads:
        if head in r.first_seed_only and seed != r.train_seeds[0]:
            continue
        policy, agent, losses, train_s = train_head(head, demos, r, seed, chunks=chunks, diffusion=diffusion,
                                                    gmm=gmm, mse_loss=mse_loss)
        run = coverage_run(agent, seed, r.n_eval)
        run.update(train_s=train_s, final_loss=float(np.mean(losses[-200:])))
        runs[head] = run
        if seed == r.train_seeds[0] and head == "diffusion":
            figures = [str(f) for f in _gifs(ctx, r, agent)]
    print(f"  PushT seed {seed}: " + ", ".join(f"{h} {np.mean(run['max_coverage']):.2f}" for h, run in runs.items())
          + f" (collected {collect_s:.0f} s, trained " + "/".join(f"{run['train_s']:.0f}" for run in runs.values())
          + " s)", flush=True)
    return {"seed": seed, "runs": runs, "collect_s": collect_s, "figures": figures}


def pusht_heads(ctx: Context) -> list[Claim]:
    from pathlib import Path

    from course_il.evaluate import format_table

    r = ctx.recipe_for("pusht")
    per_seed = ctx.shard_results.get("pusht_heads") or {seed: pusht_seed(ctx, seed) for seed in r.train_seeds}
    results: dict[str, list[dict]] = {h: [] for h in r.heads}
    gifs: list[Path] = []
    for seed in r.train_seeds:
        for head, run in per_seed[seed]["runs"].items():
            results[head].append(run)
        gifs += [Path(f) for f in per_seed[seed]["figures"]]
    rates = {h: pooled_coverage(runs) for h, runs in results.items()}
    for h, p in rates.items():
        name = h + (f" {chunk_of(h, r)}" if h.endswith("chunks") else "") + (
            f" (seed {r.train_seeds[0]})" if h in r.first_seed_only and len(r.train_seeds) > 1 else "")
        ctx.heads.append(head_row(name, ENV_ID, r.demos,
                                  pooled(results[h]), modes=counts(results[h]),
                                  train_s=p["train_s"], ms_per_action=p["ms_per_action"]))
    diff = rates["diffusion"]
    holds = diff["mean"] >= COVERAGE_GOAL
    figures = [_bar_figure(ctx, rates, r), *gifs]
    rows = [{"head": h + (f" (To, Tp, Ta) = {chunk_of(h, r)}" if h.endswith("chunks") else "")
             + (f", seed {r.train_seeds[0]} only" if h in r.first_seed_only and len(r.train_seeds) > 1 else ""),
             "mean max coverage [95% CI]": fmt_cov(p),
             "per seed": " ".join(f"{s['mean']:.2f}" for s in p["per_seed"]),
             "worst seed": f"{p['worst_seed_mean']:.2f} (seed {p['worst_seed']})",
             "final coverage": f"{p['final_coverage']:.2f}",
             "success [95% CI]": f"{100 * p['success']:.0f}% [{100 * p['success_ci95'][0]:.0f}, {100 * p['success_ci95'][1]:.0f}]",
             "train s": round(p["train_s"]), "ms/action": round(p["ms_per_action"], 2)} for h, p in rates.items()]
    published = ", ".join(f"{k} {b:.2f} best / {a:.2f} average" for k, (b, a) in PUBLISHED.items())
    ctx.sections.append(
        "## C8-PushT: a diffusion policy on PushT, beside MSE and a Gaussian mixture\n\n"
        f"Recipe: {r.describe()}; every head run by notebook 07's receding-horizon executor (one-step heads: "
        f"To = Tp = Ta = 1), evaluated on {r.n_eval} seeded episodes of at most 300 steps per training seed. "
        "Maximum coverage: the largest coverage an episode reached (PushT's score); final coverage: at its end; "
        "success: coverage >= 0.95. Intervals: 95 % normal over the pooled episodes.\n\n"
        + format_table(rows, list(rows[0]), markdown=True)
        + f"\n\nPublished (Chi et al. 2023, state observations, human demonstrations, a 1-D temporal U-Net, GPU "
          f"training): {published}. Here: scripted demonstrations, MLP heads, {r.n_steps} Adam steps on one CPU "
          "thread.\n\n" + "\n".join(f"![{f.stem}]({f.name})" for f in figures if f.suffix == ".png") + "\n\n"
        + "".join(f"Rollout: [{f.name}]({f.name})\n" for f in figures if f.suffix == ".gif"))
    measured = {h: {k: v for k, v in p.items()} for h, p in rates.items()}
    measured["recipe"] = r.describe()
    others = ", ".join(f"{h}{' (seed ' + str(r.train_seeds[0]) + ')' if h in r.first_seed_only and len(r.train_seeds) > 1 else ''} "
                       f"{fmt_cov(rates[h])}" for h in r.heads if h != "diffusion")
    return [Claim("C8-PushT", GOALS["C8-PushT"], measured, holds,
                  f"diffusion max coverage {fmt_cov(diff)} (worst seed {diff['worst_seed_mean']:.2f}); {others}",
                  points_right=diff["mean"] > rates["MSE"]["mean"] if "MSE" in rates else None)]


def _bar_figure(ctx: Context, rates: dict, r) -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.4), layout="constrained")
    names = list(rates)
    for i, h in enumerate(names):
        p = rates[h]
        ax.bar(i, p["mean"], color="tab:purple" if h.startswith("diffusion") else "tab:grey", alpha=0.8)
        ax.errorbar(i, p["mean"], yerr=[[p["mean"] - p["ci95"][0]], [p["ci95"][1] - p["mean"]]], color="black",
                    capsize=4)
        ax.scatter([i] * len(p["per_seed"]), [s["mean"] for s in p["per_seed"]], color="black", s=10, zorder=3)
    ax.axhline(COVERAGE_GOAL, color="tab:red", ls="--", lw=1, label=f"goal {COVERAGE_GOAL}")
    ax.set_xticks(range(len(names)), [n.replace(", ", "\n") for n in names])
    ax.set(ylim=(0, 1), ylabel="mean max coverage",
           title=f"PushT, {r.n_demos} '{r.demos}' demos: pooled mean (bar, 95 % CI) and per seed (dots)")
    ax.legend(loc="upper left", fontsize=8)
    path = ctx.figure("c8_pusht_heads")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def rollout_gif(agent: Any, seed: int, path: Any, every: int = 2) -> tuple[Any, Any]:
    """A GIF of one episode of ``agent`` from ``reset(seed=seed)``; returns (path, the trajectory, with its
    ``frames`` and ``final_info``)."""
    from course_il.rollout import rollout
    from course_il.viz.media import save_gif

    env = make_env(render_mode="rgb_array")
    try:
        if callable(getattr(agent, "reset", None)):
            agent.reset(seed)
        traj = rollout(env, agent, seed, render=True)
    finally:
        env.close()
    return save_gif(traj.frames, path, fps=20, every=every), traj


def _gifs(ctx: Context, r, diffusion_agent: Any) -> list:
    from course_il.experts import mixes

    paths = []
    seed = eval_seed(r.train_seeds[0])
    path, _ = rollout_gif(ExpertAgent(next(iter(mixes(ENV_ID)[r.demos].weights))), seed,
                          ctx.out_dir / "c8_pusht_expert.gif")
    paths.append(path)
    if diffusion_agent is not None:
        path, _ = rollout_gif(diffusion_agent, seed, ctx.out_dir / "c8_pusht_diffusion.gif")
        paths.append(path)
    return paths


EXPERIMENTS = {
    "pusht_heads": (pusht_heads, ("C8-PushT",)),
}
SHARDS = {"pusht_heads": (lambda ctx: ctx.recipe_for("pusht").train_seeds, pusht_seed)}
"""experiments whose training seeds can run in separate workers: name -> (its seeds, one seed's plain data);
``course-il reproduce --jobs N`` runs each seed as a job of its own and the experiment pools them"""
NOT_IN_FAST = {
    "pusht_heads": "the fast budget is too small for diffusion on PushT (calibrated on seeds 0-2: mean max coverage "
                   "0.11 after 1500 steps on 100 demonstrations, MSE 0.33; after 3000 steps with 256 units 0.41 "
                   "against MSE's 0.40 on seed 0); run the default profile",
}
"""experiments the fast profile leaves out, and why: their numbers would point the wrong way (notebook 07 still
runs in fast mode: its exercises and the receding-horizon loop, not the claim)"""
