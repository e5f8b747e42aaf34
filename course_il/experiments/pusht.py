"""Notebook 07's experiment: a diffusion policy on PushT, beside MSE and a Gaussian mixture, one step and chunks.

Every head is trained (:mod:`course_il.pusht_heads`, which notebook 07 runs once) with the kit's
``train_loop`` on the same scripted
demonstrations (``PushTRecipe.n_demos`` episodes of the expert mix ``demos``,
half cw and half ccw by default, on keypoint observations, collected from the
training seed) and run through the
receding-horizon executor of notebook 07 (``ChunkedAgent`` with its
``receding_horizon_step``; one-step heads are chunks with To = Tp = Ta = 1),
its training pairs made by notebook 07's ``chunk_demos``:

* ``MSE``: an MLP regressing the action (notebook 01's ``mse_bc_loss``);
* ``GMM``: notebook 02's mixture head (``gmm_log_prob``, ``gmm_sample``), K components;
* ``diffusion``: notebook 04's diffusion head (its schedule, loss and DDIM sampler);
* ``diffusion, chunks``: notebook 04's diffusion on (To, Tp, Ta) chunks, denoised by Diffusion Policy's 1-D
  temporal U-Net (``course_il.policies.unet.ChunkUNet``, with a moving average of its weights);
* ``flow matching, chunks``: notebook 07's flow matching on the same chunks and network;
* ``MSE, chunks`` and ``GMM, chunks``: the MSE and mixture heads over the same chunks (the mixture's K chosen
  among ``PushTRecipe.chunk_components`` by held-out NLL, ``course_il.pusht_heads.select_components``).

The metric is PushT's: per episode the **maximum coverage** reached (coverage =
area of the T inside the goal pose / the goal's area), averaged over episodes;
also the final coverage and the success rate (coverage >= 0.95 within 300
steps). Means are pooled over every episode of every training seed, with a 95 %
normal interval; the per-seed means and the worst seed beside them.

Claim **C8-PushT**: the diffusion head on chunks (U-Net, DDIM-10 at eta 1) reaches a pooled mean
maximum coverage >= 0.90 with its worst training seed >= 0.85, and is above every other
head measured beside it (MSE and the mixture, one step and on chunks, and diffusion with one
action per step).

Claim **C3-PushT** (the lecture's reason for diffusion: high-dimensional, multimodal actions): on
chunks (Tp x 2 = 16 numbers per prediction) diffusion beats the best mixture, K chosen by held-out NLL,
on many-demonstrator data, and the gap is larger there than on one-demonstrator data (the heads of
``PushTRecipe.one_demo_heads`` trained a second time on the mix "one", the short way round).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from course_il.evaluate import eval_seed, pooled, rate, worst_of
# the heads' training and evaluation, shared with notebook 07
from course_il.pusht_heads import ENV_ID, ExpertAgent, chunk_of, collect, coverage_run, mean_ci, train_head
from course_il.policies.chunked import PushTRecipe
from course_il.reproduce import Claim, Context, head_row
from course_il.viz.media import rollout_gif

NOTEBOOK = "07_pusht"
DIFFUSION_NOTEBOOK = "04_diffusion"
GMM_NOTEBOOK = "02_gaussian_mixtures"
BC_NOTEBOOK = "01_behavior_cloning"
COVERAGE_GOAL = 0.90
WORST_SEED_GOAL = 0.85
CLAIM_HEAD = PushTRecipe.CLAIM_HEAD  # diffusion on chunks
PUBLISHED = {"diffusion policy (state, CNN)": (0.95, 0.91), "LSTM-GMM (state)": (0.67, 0.61)}
"""Chi et al. (2023), PushT with state observations, max coverage: (best checkpoint, average of the last ten)"""

GOALS = {
    "C8-PushT": "on PushT (scripted demonstrations, keypoint observations) diffusion on action chunks (a 1-D "
                "temporal U-Net, DDIM-10 at eta 1) reaches >= 0.90 mean maximum coverage over an episode, pooled "
                "over the training seeds with a 95 % interval, worst seed >= 0.85, above MSE and a GMM (one step "
                "and on chunks) and one-step diffusion; flow matching on the same chunks measured beside it",
    "C3-PushT": "on PushT action chunks diffusion (U-Net, DDIM-10 at eta 1) beats a Gaussian mixture on the "
                "same chunks (K chosen by held-out NLL) on many-demonstrator data, pooled over the training seeds, "
                "and the gap is larger than on one-demonstrator data",
}
ONE = "one"
"""the demonstrator mix C3-PushT compares against ("one": every demonstration the short way round)"""


def pooled_coverage(runs: list[dict]) -> dict:
    """Pool per-seed coverage runs: mean max coverage with its interval, final coverage, success, the worst seed."""
    values = [v for r in runs for v in r["max_coverage"]]
    mean, lo, hi = mean_ci(values)
    per_seed = [{"seed": int(r["seed"]), "mean": float(np.mean(r["max_coverage"]))} for r in runs]
    worst = worst_of(per_seed, "mean")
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
    r = ctx.recipe_for("pusht")
    require(chunks.chunk_demos, chunks.receding_horizon_step, mse_loss, gmm.gmm_log_prob, gmm.gmm_sample,
            diffusion.cosine_beta_schedule, diffusion.diffusion_loss, diffusion.ddim_sample,
            *((chunks.flow_matching_loss, chunks.flow_sample) if "flow matching, chunks" in r.heads else ()))
    t0 = time.perf_counter()
    demos = collect(r, seed)
    collect_s = time.perf_counter() - t0
    figures: list[str] = []

    def run_heads(heads, demos) -> dict[str, dict]:
        runs = {}
        for head in heads:
            if head in r.first_seed_only and seed != r.train_seeds[0]:
                continue
            policy, agent, losses, train_s = train_head(head, demos, r, seed, chunks=chunks, diffusion=diffusion,
                                                        gmm=gmm, mse_loss=mse_loss, flow=chunks)
            run = coverage_run(agent, seed, r.n_eval)
            run.update(train_s=train_s, final_loss=float(np.mean(losses[-200:])))
            if hasattr(policy, "selection"):
                run["selection"] = policy.selection
            runs[head] = run
            if seed == r.train_seeds[0] and head == CLAIM_HEAD and demos is many and not figures:
                figures.extend(str(f) for f in _gifs(ctx, r, agent))
        return runs

    many = demos
    runs = run_heads(r.heads, demos)
    one: dict[str, dict] = {}
    if r.one_demo_heads:
        t1 = time.perf_counter()
        demos_one = collect(r.replace(demos=ONE), seed)
        collect_s += time.perf_counter() - t1
        one = run_heads(r.one_demo_heads, demos_one)
    print(f"  PushT seed {seed}: " + ", ".join(f"{h} {np.mean(run['max_coverage']):.2f}" for h, run in runs.items())
          + "".join(f", {h} ({ONE}) {np.mean(run['max_coverage']):.2f}" for h, run in one.items())
          + f" (trained " + "/".join(f"{run['train_s']:.0f}" for run in [*runs.values(), *one.values()]) + " s)",
          flush=True)
    return {"seed": seed, "runs": runs, "one": one, "collect_s": collect_s, "figures": figures}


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
    for h in rates:
        name = h + (f" {chunk_of(h, r)}" if h.endswith("chunks") else "") + (
            f" (seed {r.train_seeds[0]})" if h in r.first_seed_only and len(r.train_seeds) > 1 else "")
        ctx.heads.append(head_row(name, ENV_ID, r.demos, pooled(results[h]), runs=results[h]))
    diff = rates[CLAIM_HEAD]
    others = {h: p for h, p in rates.items() if h != CLAIM_HEAD and not h.startswith("flow")}
    holds = (diff["mean"] >= COVERAGE_GOAL and diff["worst_seed_mean"] >= WORST_SEED_GOAL
             and all(diff["mean"] > p["mean"] for p in others.values()))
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
        "## C8-PushT: diffusion on action chunks on PushT, beside MSE, a Gaussian mixture and one-step diffusion\n\n"
        f"Recipe: {r.describe()}; every head run by notebook 07's receding-horizon executor (one-step heads: "
        f"To = Tp = Ta = 1), evaluated on {r.n_eval} seeded episodes of at most 300 steps per training seed. "
        "Maximum coverage: the largest coverage an episode reached (PushT's score); final coverage: at its end; "
        "success: coverage >= 0.95. Intervals: 95 % normal over the pooled episodes.\n\n"
        + format_table(rows, list(rows[0]), markdown=True)
        + f"\n\nPublished (Chi et al. 2023, state observations, 200 human demonstrations, a 1-D temporal U-Net of "
          f"256/512/1024 channels, thousands of epochs on a GPU): {published}. Here: {r.n_demos} scripted "
          f"demonstrations, one-step heads as MLPs ({r.n_steps} Adam steps), the chunked heads "
          + (f"as a U-Net of {'/'.join(map(str, r.unet_channels))} channels ({r.chunk_steps} steps)"
             if r.chunk_net == "unet" else "as the eps-MLP over the flattened chunk")
          + ", on one CPU thread.\n\n" + "\n".join(f"![{f.stem}]({f.name})" for f in figures if f.suffix == ".png") + "\n\n"
        + "".join(f"Rollout: [{f.name}]({f.name})\n" for f in figures if f.suffix == ".gif"))
    measured = {h: {k: v for k, v in p.items()} for h, p in rates.items()}
    measured["recipe"] = r.describe()
    beside = ", ".join(f"{h}{' (seed ' + str(r.train_seeds[0]) + ')' if h in r.first_seed_only and len(r.train_seeds) > 1 else ''} "
                       f"{fmt_cov(rates[h])}" for h in r.heads if h != CLAIM_HEAD)
    return [Claim("C8-PushT", GOALS["C8-PushT"], measured, holds,
                  f"diffusion on chunks max coverage {fmt_cov(diff)} (worst seed {diff['worst_seed_mean']:.2f}); "
                  f"{beside}",
                  points_right=all(diff["mean"] > p["mean"] for p in others.values()) if others else None),
            c3_pusht(ctx, r, per_seed, rates)]


MIXTURE_ON_CHUNKS = "GMM, chunks"


def c3_pusht(ctx: Context, r, per_seed: dict, rates: dict) -> Claim:
    """C3-PushT from the seeds' runs: diffusion on chunks against the mixture on chunks (its K chosen by
    held-out NLL), on the many-demonstrator data and on the one-demonstrator data of ``one_demo_heads``."""
    from course_il.evaluate import format_table

    pair = (CLAIM_HEAD, MIXTURE_ON_CHUNKS)
    missing = [h for h in pair if h not in r.heads or h not in r.one_demo_heads or h in r.first_seed_only]
    if missing:
        return Claim("C3-PushT", GOALS["C3-PushT"], {"error": f"the recipe {r.name} does not train {missing} on "
                                                              f"both mixes on every seed"}, None,
                     f"not measured: {r.name} trains {', '.join(missing)} on one mix only")
    by_mix = {r.demos: {h: rates[h] for h in pair},
              ONE: {h: pooled_coverage([per_seed[s]["one"][h] for s in r.train_seeds]) for h in pair}}
    gaps = {mix: p[CLAIM_HEAD]["mean"] - p[MIXTURE_ON_CHUNKS]["mean"] for mix, p in by_mix.items()}
    ks = {mix: [int(per_seed[s]["runs" if mix == r.demos else "one"][MIXTURE_ON_CHUNKS]["selection"]["K"])
                for s in r.train_seeds] for mix in by_mix}
    holds = gaps[r.demos] > 0 and gaps[r.demos] > gaps[ONE]
    rows = [{"demonstrators": mix, "diffusion, chunks": fmt_cov(p[CLAIM_HEAD]),
             "diffusion per seed": " ".join(f"{v['mean']:.2f}" for v in p[CLAIM_HEAD]["per_seed"]),
             "GMM, chunks": fmt_cov(p[MIXTURE_ON_CHUNKS]),
             "GMM per seed": " ".join(f"{v['mean']:.2f}" for v in p[MIXTURE_ON_CHUNKS]["per_seed"]),
             "K per seed": " ".join(map(str, ks[mix])), "gap": f"{gaps[mix]:+.3f}"} for mix, p in by_mix.items()]
    ctx.sections.append(
        "## C3-PushT: diffusion against a Gaussian mixture on action chunks, many demonstrators and one\n\n"
        f"Both heads predict chunks of Tp = {r.pred_horizon} actions ({2 * r.pred_horizon} numbers) from To = "
        f"{r.obs_horizon} observations. "
        + (f"The mixture's K is chosen per seed among {r.chunk_components} by its NLL on every tenth "
           "demonstration, held out (each trained on the other nine tenths; the winner is trained again on every "
           "demonstration). "
           if len(r.chunk_components) > 1 else
           f"The mixture has K = {r.chunk_components[0]} components, trained on every demonstration (the recipe's "
           "one candidate: its docstring gives the held-out NLL of each K that was tried). ")
        + "Mean maximum coverage, pooled over the training seeds with 95 % intervals.\n\n"
        + format_table(rows, list(rows[0]), markdown=True) + "\n")
    measured = {"gap": gaps, "K": ks,
                "rates": {mix: {h: dict(p) for h, p in heads.items()} for mix, heads in by_mix.items()}}
    return Claim("C3-PushT", GOALS["C3-PushT"], measured, holds,
                 f"gap diffusion - GMM on chunks: {gaps[r.demos]:+.3f} with '{r.demos}' demos "
                 f"({fmt_cov(by_mix[r.demos][CLAIM_HEAD])} against {fmt_cov(by_mix[r.demos][MIXTURE_ON_CHUNKS])}, "
                 f"K {'/'.join(map(str, ks[r.demos]))}), {gaps[ONE]:+.3f} with '{ONE}'",
                 points_right=gaps[r.demos] > 0)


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
    one_seed = len(r.train_seeds) > 1  # a head of the first seed only says so under its bar
    ax.set_xticks(range(len(names)), [n.replace(", ", "\n") + (f"\n(seed {r.train_seeds[0]})" if one_seed and n in
                                      r.first_seed_only else "") for n in names])
    ax.set(ylim=(0, 1), ylabel="mean max coverage",
           title=f"PushT, {r.n_demos} '{r.demos}' demos: pooled mean (bar, 95 % CI) and per seed (dots)")
    ax.legend(loc="upper left", fontsize=8)
    path = ctx.figure("c8_pusht_heads")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _gifs(ctx: Context, r, diffusion_agent: Any) -> list:
    from course_il.experts import mixes

    paths = []
    seed = eval_seed(r.train_seeds[0])
    path, _ = rollout_gif(ENV_ID, ExpertAgent(next(iter(mixes(ENV_ID)[r.demos].weights))), seed,
                          ctx.out_dir / "c8_pusht_expert.gif", every=2, obs_type="keypoints")
    paths.append(path)
    if diffusion_agent is not None:
        path, _ = rollout_gif(ENV_ID, diffusion_agent, seed, ctx.out_dir / "c8_pusht_diffusion.gif", every=2,
                              obs_type="keypoints")
        paths.append(path)
    return paths


EXPERIMENTS = {
    "pusht_heads": (pusht_heads, ("C8-PushT", "C3-PushT")),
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
