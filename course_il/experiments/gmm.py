"""Notebook 02's experiment: Gaussian-mixture policies trained by maximum likelihood.

The policy is :class:`course_il.policies.gmm.GMMPolicy` (the notebook-01 MLP
trunk, a mixture head) with notebook 02's exercise functions ``gmm_log_prob``
and ``gmm_sample`` (from ``--impl``) as plug-ins, trained with the kit's
``train_loop`` on the negative log-likelihood and acting by sampling at the
recipe's temperature (:data:`course_il.policies.gmm.GMM_FULL`).

Claims (each over the training seeds, >= 5, pooled with a 95 % interval and the worst seed):

* **C2-GMM** (ObstacleAvoid, many demonstrators): the GMM (K >= 2) succeeds
  >= 95 % and passes the forks both ways (each side 30-70 % of the forks it
  passes), while a single Gaussian with a learned variance (K = 1) stays <= 30 %.
* **C2-GMM-Highway** (Highway, many demonstrators): the GMM succeeds >= 85 %
  and all three styles appear among its episodes, while MSE stays <= 30 %.

What the notebook shares with this module lives in the kit's public modules: the training and
evaluation of a head in :mod:`course_il.train_heads`, the states in front of a fork in
:mod:`course_il.decisions`, the fork sides in :mod:`course_il.evaluate`, the mixture's figure in
:mod:`course_il.viz.heads`.
"""

from __future__ import annotations

import numpy as np
import torch

from course_il.decisions import decision_obs, highway_decision, nearby_actions
from course_il.evaluate import fmt_counts, pooled, side_share, summed
from course_il.reproduce import Claim, Context, fmt_per_seed, fmt_rate, fmt_worst, head_row
from course_il.train_heads import HeadRuns, train_and_evaluate, train_gmm
from course_il.viz.heads import plot_mixture

OBSTACLE = "course_il/ObstacleAvoid-v0"
HIGHWAY = "course_il/Highway-v0"
NOTEBOOK = "02_gaussian_mixtures"
SIDE_SHARE = (0.30, 0.70)
"""each side's share of the forks passed, for "uses both ways round\""""

GOALS = {
    "C2-GMM": "on many-demonstrator ObstacleAvoid a GMM policy (K >= 2) succeeds >= 95 % and passes the forks "
              "both ways (each side 30-70 % of the forks it passes), while K = 1 with a learned variance stays <= 30 %",
    "C2-GMM-Highway": "on many-demonstrator Highway the GMM policy succeeds >= 85 % and all three styles appear in "
                      "its episodes, while MSE stays <= 30 %",
}


def gmm_runs(env_id: str, ex, recipe, act: dict, label: str) -> HeadRuns:
    """One GMM policy per training seed (:func:`course_il.train_heads.train_gmm` on many demonstrators), acting
    with ``act`` (``TorchAgent`` keywords); each record adds the mixture's mean weights over the demonstrated
    states, largest first."""
    heads = train_and_evaluate(env_id, lambda seed: train_gmm(env_id, "many", ex, recipe, seed), recipe.train_seeds,
                               recipe.n_eval, {"": act}, label=label)
    for run in heads.runs():
        trained = heads.trained[run["seed"]]
        with torch.no_grad():
            weights = trained.policy.weights(trained.demos.tensors()[0]).mean(0).numpy()
        run["mean_weights"] = sorted(np.round(weights, 3).tolist(), reverse=True)
    return heads


def _fmt_sides(s: dict[str, int]) -> str:
    share = side_share(s)
    return "no fork passed" if share is None else f"L {100 * share:.0f}% / R {100 * (1 - share):.0f}% of {s['L'] + s['R']} forks"


# ------------------------------------------------------------------ C2-GMM


def gmm_obstacle(ctx: Context) -> list[Claim]:
    from course_il.evaluate import format_table

    ex = ctx.exercises(NOTEBOOK)
    gmm = ctx.recipe_for("gmm")
    single = gmm.replace(n_components=1)
    t = gmm.temperature
    settings = {f"GMM K={gmm.n_components}": (gmm, {"mode": "sample", "temperature": t}),
                "Gaussian K=1": (single, {"mode": "sample", "temperature": t})}
    results = {name: gmm_runs(OBSTACLE, ex, recipe, act, name) for name, (recipe, act) in settings.items()}
    g_name = f"GMM K={gmm.n_components}"
    g = pooled(results[g_name].runs())
    k1 = pooled(results["Gaussian K=1"].runs(), high=True)
    g_sides = summed(results[g_name].runs(), "sides")
    share = side_share(g_sides)
    per_seed_share = [side_share(r["sides"]) for r in results[g_name].runs()]
    g["sides"], g["left_share"], g["left_share_per_seed"] = g_sides, share, per_seed_share
    k1["sides"] = summed(results["Gaussian K=1"].runs(), "sides")
    both_ways = share is not None and SIDE_SHARE[0] <= share <= SIDE_SHARE[1]
    for name, res in ((g_name, g), ("Gaussian K=1", k1)):
        runs = results[name].runs()
        ctx.heads.append(head_row(f"{name} (sample, T={t:g})", OBSTACLE, "many", res, runs=runs,
                                  modes=_fmt_sides(summed(runs, "sides"))))
    rows = []
    for name, res in ((g_name, g), ("Gaussian K=1", k1)):
        for r in results[name].runs():
            rows.append({"head": name, "seed": r["seed"], "success": f"{100 * r['successes'] / r['episodes']:.0f}%",
                         "fork sides": _fmt_sides(r["sides"]), "mean weights": " ".join(f"{w:.2f}" for w in r["mean_weights"]),
                         "final NLL": f"{r['final_loss']:.3f}", "train s": f"{r['train_s']:.0f}",
                         "end reasons": fmt_counts(r["end_reasons"])})
    figures = _obstacle_figures(ctx, results, g_name)
    ctx.sections.append("\n".join([
        "## C2-GMM: a Gaussian mixture takes one way round at a time", "",
        f"ObstacleAvoid, many demonstrators, NLL of a Gaussian-mixture head: {gmm.describe()}; K={gmm.n_components}, "
        f"std floor {gmm.min_std:g}, acting by sampling at temperature {t:g}. The same recipe with K=1 is a single "
        "Gaussian with a learned, state-dependent variance.", "",
        format_table([{"head": n, "success [95% CI]": fmt_rate(x), "worst seed": fmt_worst(x), "per seed": fmt_per_seed(x),
                       "fork sides": _fmt_sides(x["sides"])} for n, x in ((g_name, g), ("Gaussian K=1", k1))],
                     ["head", "success [95% CI]", "worst seed", "per seed", "fork sides"], markdown=True), "",
        "### per seed", "", format_table(rows, list(rows[0]), markdown=True), "",
        *[f"![{f.stem}]({f.name})" for f in figures], ""]))
    holds = g["rate"] >= 0.95 and both_ways and k1["rate"] <= 0.30
    return [Claim("C2-GMM", GOALS["C2-GMM"], {"gmm": g, "k1": k1, "recipe": gmm.describe(), "temperature": t}, holds,
                  f"GMM {fmt_rate(g)} (worst {fmt_worst(g)}), sides {_fmt_sides(g_sides)}; "
                  f"K=1 {fmt_rate(k1)} (worst {fmt_worst(k1)})", points_right=g["ci95"][0] > k1["ci95"][1])]


def _obstacle_figures(ctx: Context, results: dict[str, HeadRuns], g_name: str) -> list:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from course_il.viz import plot_trajectories

    seed = ctx.seeds[0]
    paths = []
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), layout="constrained")
    obs = decision_obs()
    for ax, name in zip(axes, (g_name, "Gaussian K=1")):
        trained = results[name].trained[seed]
        plot_mixture(ax, trained.policy, obs, nearby_actions(trained.demos, obs))
        ax.set_title(f"{name} (seed {seed}): pi(a | s) at the exit of a channel")
    path = ctx.figure("c2_gmm_mixture")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    paths.append(path)
    from course_il.viz import figure_for

    fig, axes = figure_for(OBSTACLE, rows=2)
    for ax, name in zip(axes, (g_name, "Gaussian K=1")):
        res = results[name].result(seed)
        plot_trajectories(OBSTACLE, res.trajectories[:30], ax=ax, color_by="mode", legend="below")
        ax.set_title(f"{name} (seed {seed}): {100 * res.success_rate:.0f}% success (30 episodes shown, coloured by the "
                     "way they went)")
    path = ctx.figure("c2_gmm_rollouts")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    paths.append(path)
    return paths


# ------------------------------------------------------------------ C2-GMM-Highway


def gmm_highway(ctx: Context) -> list[Claim]:
    from course_il.evaluate import format_table
    from course_il.experiments.bc import mse_runs

    ex = ctx.exercises(NOTEBOOK)
    gmm = ctx.recipe_for("gmm")
    heads = gmm_runs(HIGHWAY, ex, gmm, {"mode": "sample", "temperature": gmm.temperature}, "GMM Highway")
    runs = heads.runs()
    g = pooled(runs)
    modes = summed(runs)
    styles_seen = [m for m, v in modes.items() if m != "none" and v > 0]  # patient, overtake_left, overtake_right
    # MSE with notebook 01's exercises, the recipe of C1-Highway
    mse = pooled(mse_runs(ctx, HIGHWAY, "many", ctx.recipe, "01_behavior_cloning").runs(), high=True)
    ctx.heads.append(head_row(f"GMM K={gmm.n_components} (sample, T={gmm.temperature:g})", HIGHWAY, "many", g,
                              runs=runs))
    figures = _highway_figures(ctx, heads)
    rows = [{"seed": r["seed"], "success": f"{100 * r['successes'] / r['episodes']:.0f}%",
             "modes": fmt_counts(r["modes"]), "end reasons": fmt_counts(r["end_reasons"]),
             "mean weights": " ".join(f"{w:.2f}" for w in r["mean_weights"]), "train s": f"{r['train_s']:.0f}"} for r in runs]
    ctx.sections.append("\n".join([
        "## C2-GMM-Highway: three styles, one mixture", "",
        f"Highway, many demonstrators (patient, overtake left, overtake right): {gmm.describe()}. MSE baseline: "
        f"notebook 01's fit and loss, {ctx.recipe.describe()}.", "",
        format_table([{"head": "GMM", "success [95% CI]": fmt_rate(g), "worst seed": fmt_worst(g), "per seed": fmt_per_seed(g)},
                      {"head": "MSE", "success [95% CI]": fmt_rate(mse), "worst seed": fmt_worst(mse), "per seed": fmt_per_seed(mse)}],
                     ["head", "success [95% CI]", "worst seed", "per seed"], markdown=True), "",
        format_table(rows, list(rows[0]), markdown=True), "", *[f"![{f.stem}]({f.name})" for f in figures], ""]))
    holds = g["rate"] >= 0.85 and len(styles_seen) == 3 and mse["rate"] <= 0.30
    return [Claim("C2-GMM-Highway", GOALS["C2-GMM-Highway"], {"gmm": g, "modes": modes, "mse": mse}, holds,
                  f"GMM {fmt_rate(g)} (worst {fmt_worst(g)}), styles seen {len(styles_seen)}/3; "
                  f"MSE {fmt_rate(mse)} (worst {fmt_worst(mse)})", points_right=g["ci95"][0] > mse["ci95"][1])]


def _highway_figures(ctx: Context, heads: HeadRuns) -> list:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    seed = ctx.seeds[0]
    trained = heads.trained[seed]
    obs, style_act, demo_act = highway_decision(trained.demos)
    fig, ax = plt.subplots(figsize=(6, 4.6), layout="constrained")
    plot_mixture(ax, trained.policy, obs, demo_act, lim=((-1.1, 1.1), (-1.15, 1.1)),
                 labels=("steering (action 0)", "acceleration (action 1)"), style_actions=style_act)
    ax.set_title(f"GMM on Highway (seed {seed}): pi(a | s) at the first decision state")
    path = ctx.figure("c2_gmm_highway_mixture")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]


EXPERIMENTS = {
    "gmm_obstacle": (gmm_obstacle, ("C2-GMM",)),
    "gmm_highway": (gmm_highway, ("C2-GMM-Highway",)),
}
