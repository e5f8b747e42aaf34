"""Notebook 03's experiment: binned heads, autoregressive against factorized.

Both heads cut each action dimension into ``N`` bins and are trained by
maximum likelihood with the kit's ``train_loop``; the exercise functions of
notebook 03 (``discretize``, ``undiscretize``, ``ar_log_prob``, ``ar_sample``,
from ``--impl``) are their plug-ins. The only difference: the autoregressive
head's dimension ``d`` sees the bins already chosen, the factorized head's
does not.

Claims:

* **C4** (Highway, many demonstrators): at the decision states the
  autoregressive head's *inconsistent-action rate* is <= 5 %, the factorized
  head's >= 25 %; the autoregressive head succeeds >= 85 % and the factorized
  head measurably less (its pooled 95 % interval lies below the autoregressive
  one's pooled rate).
* **C4-Obstacle** (ObstacleAvoid, many demonstrators): both binned heads
  succeed >= 90 %.

The **inconsistent-action rate** (:func:`course_il.decisions.inconsistent_rate`): the decision
states are, in every demonstration episode, the first step at which the
demonstrators disagree (asked at that very state, the styles' actions differ
by more than ``DISAGREE`` in some dimension; before it they all do the same).
At each decision state every style's own action is known (``expert.label``),
and so is the action every style took one step earlier (``"before"``: the
state one step earlier is all but identical, so a smooth network blends the
two; that action was demonstrated, it is no invented combination). A sampled
joint action *belongs to a style* if it is within ``STYLE_TOL`` of that
style's action in every dimension (max-norm), and is *inconsistent* if it
belongs to none of them. The rate is the fraction of inconsistent samples over
``N_SAMPLES`` samples at each decision state.

Calibration (full binned recipe: 100 demos, 2000 steps, MLP 2 x 128, lr 3e-3,
11 bins, acting temperature 0.5, 50 evaluation episodes per seed; Highway as in
the working tree of 2026-12-15 04:16 UTC, before the roadworks commit 6779fbc):

| seeds | head | Highway inconsistent | Highway success | ObstacleAvoid success |
|---|---|---|---|---|
| 0-4 (calibration) | autoregressive | 0.6 % (0.2-1.1 per seed) | 2 % | 100 % (every seed) |
| 0-4 (calibration) | factorized | 41 % (29-52) | 1 % | 100 % (every seed) |
| 10-14 (fresh) | autoregressive | 0.8 % [0.6, 1.0] (0.4-1.4) | 2 % [1, 4] | 98 % [95, 99], worst 88 % (seed 13) |
| 10-14 (fresh) | factorized | 39.6 % [38.6, 40.6] (23-56) | 2 % [1, 4] | 100 % [98, 100] |

Re-measured on the Highway of commit 6779fbc (roadworks chute, decision 7.5-9.5 m
behind the lead; working tree of 04:58 UTC), seeds 10-14, same recipe: factorized
inconsistent 60 % [59, 61] (50-65 per seed), success 1 % [0, 3], mostly
collisions (146 of 250: straight on at full throttle into the slow car);
autoregressive inconsistent 5.2 % [4.8, 5.7] (3.7-7.5 per seed), success 2 %
[1, 4], mostly between_lanes / off_road (213 of 250).

So the inconsistent-action half of C4 and C4-Obstacle hold (the autoregressive
rate at the 5 % line on the newest road); the success half of C4 does not: neither binned head keeps its lane on that Highway. Its lane
keeping uses steering corrections far below a bin (median |steer| 0.0034, 90 %
below 0.021 on [-1, 1]: 97 % of the steering labels fall into the centre bin
at 11 bins, 84 % at 81), so a binned policy steers exactly straight and drifts
out of its lane (one demonstrator alone: 0 %, where MSE gets 100 %). Without the
crosswind (``wind_std=0``, same road and recipe, seeds 10-14) one demonstrator
gives 100 % (11 and 41 bins, greedy), and many demonstrators give the
factorized head 27 % [22, 33] (154 of 250 episodes end in a collision) against
the autoregressive head's 47 % [41, 53] (inconsistent 60 % against 7 %); the
autoregressive failures are then lane changes that overshoot or do not settle
(off_road 76, between_lanes 43): settling in a lane is again a sub-bin
correction. With the
(vx, vy) order the autoregressive head stalled on ObstacleAvoid seed 2 (32 %);
hence ``ORDER``.

What the notebook shares with this module lives in the kit's public modules: the decision states and
the rate in :mod:`course_il.decisions`, the heads' training (and ``ORDER``) in
:mod:`course_il.train_heads`, the figures in :mod:`course_il.viz.heads`.
"""

from __future__ import annotations

from typing import Any

from course_il.decisions import N_SAMPLES, STYLE_TOL, decision_states, inconsistent_rate
from course_il.evaluate import counts, pooled
from course_il.reproduce import Claim, Context, fmt_per_seed, fmt_rate, fmt_worst, head_row
from course_il.train import TrainedPolicy
from course_il.train_heads import bins_sweep, train_and_evaluate, train_head
from course_il.viz.heads import plot_bins_sweep, plot_joint_histograms

HIGHWAY = "course_il/Highway-v0"
OBSTACLE = "course_il/ObstacleAvoid-v0"
NOTEBOOK = "03_autoregressive"
HEAD_NAMES = {"autoregressive": "autoregressive bins", "factorized": "factorized bins"}

GOALS = {
    "C4": "on many-demonstrator Highway, at the decision states, the autoregressive head's inconsistent-action "
          "rate is <= 5 % and the factorized head's >= 25 %; the autoregressive head succeeds >= 85 % and the "
          "factorized head measurably less",
    "C4-Obstacle": "on many-demonstrator ObstacleAvoid both binned heads (autoregressive, factorized) succeed >= 90 %",
}


# ------------------------------------------------------------------ the experiment of `course-il reproduce`


def _run_env(ctx: Context, env_id: str, recipe, ex, with_decisions: bool) -> dict[str, Any]:
    """Both heads, one training run per seed on the same demonstrations: per-seed records (with the
    inconsistent-action rate at the decision states, if asked), and the first seed's policies for the figures."""
    from course_il.data import collect_demos
    from course_il.experts import mixes

    demos = {seed: collect_demos(env_id, mixes(env_id)["many"], recipe.n_demos, seed=seed, progress=False)
             for seed in recipe.train_seeds}
    ds = {seed: decision_states(d) for seed, d in demos.items()} if with_decisions else {}

    def trainer(kind: str):
        def train(seed: int) -> TrainedPolicy:
            policy, losses, seconds = train_head(kind, env_id, demos[seed], recipe, seed, ex)
            return TrainedPolicy(policy, demos[seed], losses, seconds)
        return train

    runs: dict[str, list[dict]] = {}
    first = recipe.train_seeds[0]
    keep: dict[str, Any] = {"demos": demos[first], "decisions": ds.get(first)}
    for kind in ("factorized", "autoregressive"):
        heads = train_and_evaluate(env_id, trainer(kind), recipe.train_seeds, recipe.n_eval,
                                   {"": {"temperature": recipe.temperature}})
        runs[kind] = heads.runs()
        for run in runs[kind] if ds else []:
            inc = inconsistent_rate(heads.trained[run["seed"]].policy, ds[run["seed"]], seed=run["seed"],
                                    temperature=recipe.temperature)
            run.update(inconsistent=inc["inconsistent"], samples=inc["samples"], style_share=inc["style_share"])
        keep[kind] = (heads.trained[first].policy, heads.result(first))
    return {"runs": runs, "keep": keep}


def binned_heads(ctx: Context) -> list[Claim]:
    from course_il.evaluate import format_table

    ex = ctx.exercises(NOTEBOOK)
    recipe = ctx.recipe_for("binned")
    hw = _run_env(ctx, HIGHWAY, recipe, ex, with_decisions=True)
    ob = _run_env(ctx, OBSTACLE, recipe, ex, with_decisions=False)
    success = {(env, kind): pooled(res["runs"][kind]) for env, res in (("Highway", hw), ("ObstacleAvoid", ob))
               for kind in ("factorized", "autoregressive")}
    inc = {kind: pooled(hw["runs"][kind], count="inconsistent", total="samples", high=kind == "autoregressive")
           for kind in ("autoregressive", "factorized")}
    for (env, kind), res in success.items():
        runs = (hw if env == "Highway" else ob)["runs"][kind]
        ctx.heads.append(head_row(HEAD_NAMES[kind], HIGHWAY if env == "Highway" else OBSTACLE, "many", res,
                                  runs=runs))
    figures = _figures(ctx, hw, ob, recipe)
    rows = []
    for (env, kind), res in success.items():
        row = {"env": env, "head": kind, "success [95% CI]": fmt_rate(res), "worst seed": fmt_worst(res),
               "per seed": fmt_per_seed(res)}
        if env == "Highway":
            row["inconsistent [95% CI]"] = fmt_rate(inc[kind])
            row["inconsistent worst seed"] = fmt_worst(inc[kind])
            row["end reasons"] = counts(hw["runs"][kind], "end_reasons")
        else:
            row["inconsistent [95% CI]"] = row["inconsistent worst seed"] = "-"
            row["end reasons"] = counts(ob["runs"][kind], "end_reasons")
        rows.append(row)
    ctx.sections.append("\n".join([
        "## C4 / C4-Obstacle: binned heads, autoregressive against factorized", "",
        f"Many demonstrators, {recipe.describe()}, {recipe.n_bins} bins per dimension, acting at temperature "
        f"{recipe.temperature:g}. Inconsistent-action rate: at each demonstration episode's decision state (the "
        f"first step where the styles disagree), the share of {N_SAMPLES} sampled joint actions that are within "
        f"{STYLE_TOL} (max-norm) of no style's action and of no action demonstrated one step earlier. For the "
        "factorized head's inconsistent rate the worst seed is the lowest.", "",
        format_table(rows, list(rows[0]), markdown=True), "",
        *[f"![{f.stem}]({f.name})" for f in figures], ""]))
    ar_s, fa_s = success[("Highway", "autoregressive")], success[("Highway", "factorized")]
    c4_holds = (inc["autoregressive"]["rate"] <= 0.05 and inc["factorized"]["rate"] >= 0.25
                and ar_s["rate"] >= 0.85 and fa_s["ci95"][1] < ar_s["rate"])
    ob_a, ob_f = success[("ObstacleAvoid", "autoregressive")], success[("ObstacleAvoid", "factorized")]
    return [
        Claim("C4", GOALS["C4"], {"inconsistent": inc, "success": {"autoregressive": ar_s, "factorized": fa_s},
                                  "recipe": recipe.describe()}, c4_holds,
              f"inconsistent AR {fmt_rate(inc['autoregressive'])} vs factorized {fmt_rate(inc['factorized'])}; "
              f"success AR {fmt_rate(ar_s)} (worst {fmt_worst(ar_s)}) vs factorized {fmt_rate(fa_s)}",
              points_right=inc["autoregressive"]["ci95"][1] < inc["factorized"]["ci95"][0]
              and ar_s["rate"] >= fa_s["rate"]),
        Claim("C4-Obstacle", GOALS["C4-Obstacle"], {"autoregressive": ob_a, "factorized": ob_f,
                                                    "recipe": recipe.describe()},
              ob_a["rate"] >= 0.90 and ob_f["rate"] >= 0.90,
              f"AR {fmt_rate(ob_a)} (worst {fmt_worst(ob_a)}), factorized {fmt_rate(ob_f)} (worst {fmt_worst(ob_f)})",
              # above the 30 % that C1 calls MSE's failure on the same data
              points_right=min(ob_a["ci95"][0], ob_f["ci95"][0]) > 0.30),
    ]


def _figures(ctx: Context, hw: dict, ob: dict, recipe) -> list:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from course_il.viz import plot_trajectories

    paths = []
    heads = {kind: hw["keep"][kind][0] for kind in ("factorized", "autoregressive")}
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2), sharex=True, sharey=True, constrained_layout=True)
    plot_joint_histograms(axes, hw["keep"]["decisions"], heads, n_bins=recipe.n_bins, temperature=recipe.temperature)
    fig.suptitle(f"Highway decision states: joint (steer, accel), seed {recipe.train_seeds[0]}")
    paths.append(ctx.figure("c4_joint_histogram"))
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(4, 1, figsize=(12, 11), constrained_layout=True)
    for ax, (env, res, kind) in zip(axes, [(HIGHWAY, hw, "factorized"), (HIGHWAY, hw, "autoregressive"),
                                           (OBSTACLE, ob, "factorized"), (OBSTACLE, ob, "autoregressive")]):
        trajs = res["keep"][kind][1].trajectories[:20]
        try:
            plot_trajectories(env, trajs, ax=ax, color_by="mode")
        except Exception as exc:  # an env whose drawing is broken must not cost the claims
            ax.text(0.5, 0.5, f"could not draw: {type(exc).__name__}: {exc}", ha="center", transform=ax.transAxes)
        ax.set_title(f"{env.split('/')[-1]}, {kind} head: {100 * res['keep'][kind][1].success_rate:.0f}% success")
    paths.append(ctx.figure("c4_rollouts"))
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)

    if not ctx.fast:
        sweep = bins_sweep(HIGHWAY, hw["keep"]["demos"], hw["keep"]["decisions"], recipe, ctx.exercises(NOTEBOOK),
                           seed=recipe.train_seeds[0], n_eval=min(recipe.n_eval, 30))
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
        plot_bins_sweep(sweep, axes)
        fig.suptitle("Highway: success and inconsistent actions against the number of bins")
        paths.append(ctx.figure("c4_bins_sweep"))
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths


EXPERIMENTS = {"binned_heads": (binned_heads, ("C4", "C4-Obstacle"))}
