"""Notebooks 05 and 06's experiments: compounding errors, DAgger and expert intervention.

The exercise functions come from ``--impl``: ``expected_mistakes`` (notebook
05) counts the mistakes, ``dagger`` and ``hg_dagger`` (notebook 06) collect the
data. The budget is :class:`course_il.interactive.DaggerRecipe`
(``ctx.recipe_for("dagger")``) on the context's training seeds.

Claims:

* **C5** (GridWorld, lava corridor, learner error rate ε): BC's expected
  mistakes over a horizon T grow superlinearly (log-log slope >= 1.5 over
  ``horizons``, where εT <= 1), DAgger's near linearly (slope <= 1.2). Slopes
  are least-squares fits of log mistakes on log T: of the seed-pooled mean curve,
  and per seed (the worst seed is BC's lowest and DAgger's highest slope).
* **C6** (Highway, one demonstrator, crosswind): DAgger reaches >= 95 % of the
  expert's success with at most a third of the expert labels that BC needs for
  the same success (or BC does not reach it within the labels tried). Labels are
  counted as demonstration steps plus labelled states; each seed's DAgger run is
  measured after every round, BC at ``hw_bc_demos`` demonstrations.
* **C7** (Highway): HG-DAgger reaches DAgger's success (its pooled final success
  at least DAgger's minus 5 points) with fewer expert labels and fewer unsafe
  events (failed episodes) during data collection, summed over the seeds.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from course_il.evaluate import eval_seed, pooled, worst_of
from course_il.interactive import unsafe_state
from course_il.reproduce import Claim, Context, fmt_rate, fmt_worst

GRID = "course_il/GridWorld-v0"
HIGHWAY = "course_il/Highway-v0"

GOALS = {
    "C5": "on GridWorld's lava corridor, BC's expected mistakes grow superlinearly in the horizon T (log-log slope "
          ">= 1.5 where eps*T <= 1) while DAgger's stay near linear (slope <= 1.2)",
    "C6": "on Highway, DAgger reaches >= 95 % of the expert's success with at most a third of the expert labels BC "
          "needs for the same success (or BC does not reach it within the labels tried)",
    "C7": "on Highway, HG-DAgger reaches DAgger's success (within 5 points) with fewer expert labels and fewer unsafe "
          "events during data collection",
}


def _slope(horizons: np.ndarray, mistakes: np.ndarray) -> float:
    m = np.maximum(np.asarray(mistakes, dtype=np.float64), 1e-9)
    return float(np.polyfit(np.log(horizons), np.log(m), 1)[0])


def _t_interval(values: list[float]) -> list[float]:
    """95 % t-interval of the mean of per-seed values."""
    from math import sqrt

    v = np.asarray(values, dtype=np.float64)
    if len(v) < 2:
        return [float(v.mean()), float(v.mean())]
    t = {2: 12.71, 3: 4.30, 4: 3.18, 5: 2.78, 6: 2.57, 7: 2.45, 8: 2.36, 9: 2.31, 10: 2.26}.get(len(v), 2.0)
    half = t * float(v.std(ddof=1)) / sqrt(len(v))
    return [float(v.mean() - half), float(v.mean() + half)]


# ====================================================================== C5: GridWorld


def _c5(ctx: Context, R: Any, ex05: Any, ex06: Any) -> tuple[Claim, dict]:
    import gymnasium as gym

    from course_il.experts import make_expert
    from course_il.interactive import constant_beta, expert_demos, make_fit
    from course_il.policies.discrete import CellTableAgent, make_discrete_policy

    env = gym.make(GRID, map_name="lava_corridor")
    expert = make_expert(env, "left")
    horizons = np.array(R.horizons)
    per_seed = []
    for seed in R.train_seeds:
        t0 = time.perf_counter()
        demos = expert_demos(env, expert, R.n_demos, seed=seed)
        obs_dim = demos.obs.shape[1]
        bc = make_discrete_policy("mlp", obs_dim, hidden=R.hidden, depth=R.depth, seed=seed, epsilon=R.epsilon)
        make_fit(n_steps=R.n_steps, batch_size=R.batch_size, lr=R.lr, seed=seed)(bc, demos)
        dg = make_discrete_policy("mlp", obs_dim, hidden=R.hidden, depth=R.depth, seed=seed, epsilon=R.epsilon)
        result = ex06.dagger(env, expert, dg, make_fit(n_steps=R.round_steps, batch_size=R.batch_size, lr=R.lr,
                                                       seed=seed), demos, R.n_rounds, R.episodes_per_round,
                             constant_beta(0.0), seed)
        curves = {}
        for name, policy in (("BC", bc), ("DAgger", dg)):
            agent = CellTableAgent.from_policy(policy, env, seed=seed)
            curves[name] = [float(ex05.expected_mistakes(env, agent, expert, int(T), R.n_mistake_episodes(T),
                                                         eval_seed(seed))) for T in horizons]
        per_seed.append({"seed": seed, "bc": curves["BC"], "dagger": curves["DAgger"],
                         "bc_slope": _slope(horizons, curves["BC"]), "dagger_slope": _slope(horizons, curves["DAgger"]),
                         "dagger_labels": int(result.n_expert_labels), "seconds": time.perf_counter() - t0})
        print(f"  C5 seed {seed}: slope BC {per_seed[-1]['bc_slope']:.2f}, DAgger {per_seed[-1]['dagger_slope']:.2f} "
              f"({per_seed[-1]['seconds']:.1f} s)", flush=True)
    bc_mean = np.mean([r["bc"] for r in per_seed], axis=0)
    dg_mean = np.mean([r["dagger"] for r in per_seed], axis=0)
    bc_worst, dg_worst = worst_of(per_seed, "bc_slope"), worst_of(per_seed, "dagger_slope", high=True)
    m = {"horizons": horizons.tolist(), "epsilon": R.epsilon,
         "bc": {"mean_mistakes": bc_mean.tolist(), "slope": _slope(horizons, bc_mean),
                "slope_ci95": _t_interval([r["bc_slope"] for r in per_seed]),
                "worst_seed": bc_worst["seed"], "worst_seed_slope": bc_worst["bc_slope"]},
         "dagger": {"mean_mistakes": dg_mean.tolist(), "slope": _slope(horizons, dg_mean),
                    "slope_ci95": _t_interval([r["dagger_slope"] for r in per_seed]),
                    "worst_seed": dg_worst["seed"], "worst_seed_slope": dg_worst["dagger_slope"]},
         "per_seed": per_seed}
    holds = m["bc"]["slope"] >= 1.5 and m["dagger"]["slope"] <= 1.2
    b, d = m["bc"], m["dagger"]
    summary = (f"slope BC {b['slope']:.2f} [{b['slope_ci95'][0]:.2f}, {b['slope_ci95'][1]:.2f}] (worst {b['worst_seed_slope']:.2f}, "
               f"seed {b['worst_seed']}) vs DAgger {d['slope']:.2f} [{d['slope_ci95'][0]:.2f}, {d['slope_ci95'][1]:.2f}] "
               f"(worst {d['worst_seed_slope']:.2f}, seed {d['worst_seed']})")
    return Claim("C5", GOALS["C5"], m, holds, summary, points_right=b["slope"] > d["slope"]), m


# ====================================================================== C6 / C7: Highway


def _highway(ctx: Context, R: Any, ex06: Any) -> dict:
    import gymnasium as gym
    import torch

    from course_il.evaluate import evaluate
    from course_il.experts import make_expert
    from course_il.interactive import constant_beta, expert_demos, make_fit
    from course_il.policies import TorchAgent, policy_for_env

    def regression_loss(policy, obs, act):
        return torch.nn.functional.mse_loss(policy(obs), act)

    env = gym.make(HIGHWAY)
    driver = make_expert(env, "patient")
    out = {"expert": [], "bc": [], "dagger": [], "hg": []}
    for seed in R.train_seeds:
        t0 = time.perf_counter()
        es = eval_seed(seed)

        def success(policy) -> dict:
            res = evaluate(HIGHWAY, TorchAgent(policy), n_episodes=R.hw_eval, seed=es)
            return {"successes": res.n_success, "episodes": res.n_episodes}

        ex_res = evaluate(HIGHWAY, driver, n_episodes=R.hw_eval, seed=es)
        out["expert"].append({"seed": seed, "successes": ex_res.n_success, "episodes": ex_res.n_episodes})
        all_demos = expert_demos(env, driver, max(R.hw_bc_demos), seed=seed)
        bc_points = []
        for n in R.hw_bc_demos:
            demos = all_demos.subset(np.arange(n))
            policy = policy_for_env(HIGHWAY, hidden=R.hidden, depth=R.depth, seed=seed)
            make_fit(regression_loss, n_steps=R.hw_steps, batch_size=256, lr=1e-3, seed=seed)(policy, demos)
            bc_points.append({"labels": len(demos), **success(policy)})
        out["bc"].append({"seed": seed, "points": bc_points})
        demos = all_demos.subset(np.arange(R.hw_demos))

        def tapped():
            # the first call is behavior cloning on the demonstrations, with BC's own budget (so DAgger starts
            # where BC at hw_demos demonstrations is); every retraining after a round is a warm start
            points = []
            first = make_fit(regression_loss, n_steps=R.hw_steps, batch_size=256, lr=1e-3, seed=seed)
            again = make_fit(regression_loss, n_steps=R.hw_round_steps, batch_size=256, lr=R.hw_round_lr, seed=seed)

            def fit_fn(policy, dataset):
                losses = (again if points else first)(policy, dataset)
                points.append({"labels": len(dataset), **success(policy)})
                return losses

            return fit_fn, points

        for key, run in (("dagger", lambda pol, f: ex06.dagger(env, driver, pol, f, demos, R.n_rounds,
                                                                R.hw_episodes, constant_beta(0.0), seed)),
                         ("hg", lambda pol, f: ex06.hg_dagger(env, driver, pol, f, demos, R.n_rounds, R.hw_episodes,
                                                              unsafe_state, seed))):
            fit_fn, points = tapped()
            result = run(policy_for_env(HIGHWAY, hidden=R.hidden, depth=R.depth, seed=seed), fit_fn)
            out[key].append({"seed": seed, "points": points, "n_expert_labels": int(result.n_expert_labels),
                             "n_unsafe": int(result.n_unsafe), "n_interventions": int(result.n_interventions),
                             "labels_total": len(result.dataset)})
        print(f"  Highway seed {seed}: expert {ex_res.success_rate:.0%}; BC "
              + " ".join(f"{p['labels']}:{p['successes']}/{p['episodes']}" for p in bc_points)
              + "; DAgger " + " ".join(f"{p['labels']}:{p['successes']}" for p in out["dagger"][-1]["points"])
              + f" (unsafe {out['dagger'][-1]['n_unsafe']}); HG " + " ".join(f"{p['labels']}:{p['successes']}"
                                                                            for p in out["hg"][-1]["points"])
              + f" (unsafe {out['hg'][-1]['n_unsafe']}) ({time.perf_counter() - t0:.0f} s)", flush=True)
    return out


def _first_reaching(points: list[dict], target: float) -> int | None:
    for p in points:
        if p["successes"] / p["episodes"] >= target:
            return int(p["labels"])
    return None


def _c6_c7(hw: dict) -> tuple[Claim, Claim]:
    expert = pooled(hw["expert"])
    target = 0.95 * expert["rate"]
    seeds = []
    for bc, dg, hg in zip(hw["bc"], hw["dagger"], hw["hg"]):
        seeds.append({"seed": bc["seed"], "dagger_labels_to_target": _first_reaching(dg["points"], target),
                      "bc_labels_to_target": _first_reaching(bc["points"], target),
                      "bc_max_labels": max(p["labels"] for p in bc["points"]),
                      "hg_labels_to_target": _first_reaching(hg["points"], target)})
    dagger_final = pooled([{"seed": d["seed"], **d["points"][-1]} for d in hw["dagger"]])
    hg_final = pooled([{"seed": h["seed"], **h["points"][-1]} for h in hw["hg"]])
    bc_by_n = {}
    for k in range(len(hw["bc"][0]["points"])):
        bc_by_n[hw["bc"][0]["points"][k]["labels"]] = pooled([{"seed": b["seed"], **b["points"][k]} for b in hw["bc"]])
    # C6, per seed: DAgger's labels to the target, and whether BC needed at least 3x as many (or never got there
    # within what was tried, when that is at least 3x DAgger's)
    ok = []
    for s in seeds:
        d, b = s["dagger_labels_to_target"], s["bc_labels_to_target"]
        ok.append(d is not None and ((b is not None and d <= b / 3) or (b is None and s["bc_max_labels"] >= 3 * d)))
    c6_holds = all(ok) and dagger_final["rate"] >= target
    labels_d = [s["dagger_labels_to_target"] for s in seeds]
    labels_b = [s["bc_labels_to_target"] for s in seeds]
    c6 = Claim("C6", GOALS["C6"], {"expert": expert, "target": target, "dagger_final": dagger_final,
                                    "bc_by_labels": bc_by_n, "per_seed": seeds, "per_seed_holds": ok}, c6_holds,
               f"target {100 * target:.0f}%: DAgger final {fmt_rate(dagger_final)} (worst {fmt_worst(dagger_final)}), "
               f"labels to target {labels_d} vs BC {labels_b} (BC tried up to {seeds[0]['bc_max_labels']}); "
               f"{sum(ok)}/{len(ok)} seeds hold",
               points_right=dagger_final["rate"] > _bc_with_as_many_labels(bc_by_n, np.mean([d["labels_total"] for d in
                                                                                           hw["dagger"]]))["rate"])
    unsafe_d = sum(d["n_unsafe"] for d in hw["dagger"])
    unsafe_h = sum(h["n_unsafe"] for h in hw["hg"])
    labels_dt = float(np.mean([d["labels_total"] for d in hw["dagger"]]))
    labels_ht = float(np.mean([h["labels_total"] for h in hw["hg"]]))
    c7_holds = hg_final["rate"] >= dagger_final["rate"] - 0.05 and labels_ht < labels_dt and unsafe_h < unsafe_d
    c7 = Claim("C7", GOALS["C7"], {"dagger_final": dagger_final, "hg_final": hg_final, "labels_dagger": labels_dt,
                                    "labels_hg": labels_ht, "unsafe_dagger": unsafe_d, "unsafe_hg": unsafe_h,
                                    "interventions_hg": sum(h["n_interventions"] for h in hw["hg"])}, c7_holds,
               f"HG-DAgger {fmt_rate(hg_final)} (worst {fmt_worst(hg_final)}) with {labels_ht:.0f} labels, "
               f"{unsafe_h} unsafe vs DAgger {fmt_rate(dagger_final)} with {labels_dt:.0f} labels, {unsafe_d} unsafe",
               points_right=labels_ht < labels_dt and unsafe_h <= unsafe_d
               and hg_final["rate"] >= dagger_final["rate"] - 0.15)
    return c6, c7


def _bc_with_as_many_labels(bc_by_n: dict, labels: float) -> dict:
    """Behavior cloning's pooled result with the most labels that are no more than ``labels`` (else its fewest)."""
    within = [n for n in bc_by_n if n <= labels]
    return bc_by_n[max(within) if within else min(bc_by_n)]


# ====================================================================== figures and report


def _figures(ctx: Context, c5: dict, hw: dict) -> list:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FixedLocator, NullFormatter, ScalarFormatter

    paths = []
    horizons = np.array(c5["horizons"])
    fig, ax = plt.subplots(figsize=(7, 5), constrained_layout=True)
    for key, colour, name in (("bc", "tab:red", "BC"), ("dagger", "tab:blue", "DAgger")):
        for r in c5["per_seed"]:
            ax.plot(horizons, r[key], color=colour, lw=0.7, alpha=0.35)
        ax.plot(horizons, c5[key]["mean_mistakes"], "o-", color=colour, lw=2.2,
                label=f"{name}: slope {c5[key]['slope']:.2f} (seeds: thin lines)")
    eps = 0.75 * c5["epsilon"]
    t = np.geomspace(horizons[0], horizons[-1], 50)
    ax.plot(t, eps * t, "k--", lw=1, label=r"$\varepsilon T$ (slope 1)")
    ax.plot(t, eps * t ** 2, "k:", lw=1, label=r"$\varepsilon T^2$ (slope 2)")
    ax.set(xscale="log", yscale="log", xlabel="horizon T", ylabel="expected mistakes over T steps",
           title=f"C5: lava corridor, learner error rate {c5['epsilon']}")
    ax.xaxis.set_major_locator(FixedLocator(horizons)); ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.legend(fontsize=8); ax.grid(alpha=0.3, which="both")
    paths.append(ctx.figure("c5_mistakes_vs_horizon")); fig.savefig(paths[-1], dpi=110); plt.close(fig)

    colours = {"bc": "tab:grey", "dagger": "tab:blue", "hg": "tab:green"}
    names = {"bc": "BC, more demonstrations", "dagger": "DAgger", "hg": "HG-DAgger"}
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.3), gridspec_kw={"width_ratios": [2, 1]}, constrained_layout=True)
    ax = axes[0]
    for key in ("bc", "dagger", "hg"):
        for run in hw[key]:
            n = [p["labels"] for p in run["points"]]
            s = [100 * p["successes"] / p["episodes"] for p in run["points"]]
            ax.plot(n, s, "o-", color=colours[key], lw=1, alpha=0.5, ms=3,
                    label=names[key] if run is hw[key][0] else None)
    expert = 100 * np.mean([e["successes"] / e["episodes"] for e in hw["expert"]])
    ax.axhline(0.95 * expert, color="k", ls="--", lw=0.8, label="95 % of the expert's success")
    ax.set(xscale="log", xlabel="expert labels (demonstration steps + labelled states)", ylabel="success (%)",
           title="C6/C7: Highway, one demonstrator (one line per seed)", ylim=(-3, 103))
    ax.grid(alpha=0.3, which="both"); ax.legend(fontsize=8)
    unsafe = {names[k]: sum(r["n_unsafe"] for r in hw[k]) for k in ("dagger", "hg")}
    bars = axes[1].bar(list(unsafe), list(unsafe.values()), color=[colours["dagger"], colours["hg"]])
    axes[1].bar_label(bars, labels=[str(v) for v in unsafe.values()])
    axes[1].set_ylim(0, max(1, *unsafe.values()) * 1.2)
    axes[1].set(ylabel="failed episodes during collection (all seeds)", title="unsafe events while collecting data")
    paths.append(ctx.figure("c6_c7_highway_labels")); fig.savefig(paths[-1], dpi=110); plt.close(fig)
    return paths


def compounding_and_dagger(ctx: Context) -> list[Claim]:
    R = ctx.recipe_for("dagger")
    ex05 = ctx.exercises("05_covariate_shift")
    ex06 = ctx.exercises("06_dagger")
    t0 = time.perf_counter()
    c5, m5 = _c5(ctx, R, ex05, ex06)
    t5 = time.perf_counter() - t0
    hw = _highway(ctx, R, ex06)
    t67 = time.perf_counter() - t0 - t5
    c6, c7 = _c6_c7(hw)
    figures = _figures(ctx, m5, hw)
    from course_il.evaluate import format_table

    rows5 = [{"seed": r["seed"], "BC mistakes": " ".join(f"{x:.3g}" for x in r["bc"]), "BC slope": f"{r['bc_slope']:.2f}",
              "DAgger mistakes": " ".join(f"{x:.3g}" for x in r["dagger"]), "DAgger slope": f"{r['dagger_slope']:.2f}",
              "DAgger labels": r["dagger_labels"]} for r in m5["per_seed"]]
    rows6 = []
    for bc, dg, hg in zip(hw["bc"], hw["dagger"], hw["hg"]):
        rows6.append({"seed": bc["seed"],
                      "BC (labels: success)": " ".join(f"{p['labels']}:{100 * p['successes'] / p['episodes']:.0f}%" for p in bc["points"]),
                      "DAgger": " ".join(f"{p['labels']}:{100 * p['successes'] / p['episodes']:.0f}%" for p in dg["points"]),
                      "HG-DAgger": " ".join(f"{p['labels']}:{100 * p['successes'] / p['episodes']:.0f}%" for p in hg["points"]),
                      "unsafe D/HG": f"{dg['n_unsafe']}/{hg['n_unsafe']}", "interventions": hg["n_interventions"]})
    ctx.sections.append("\n".join([
        "## C5: compounding errors; C6/C7: DAgger and expert intervention", "",
        f"Budget: {R.describe()}; learner error rate epsilon {R.epsilon}, horizons {list(R.horizons)} "
        f"({R.mistake_steps} steps per horizon), DAgger {R.n_rounds} rounds x {R.episodes_per_round} episodes "
        f"({R.round_steps} steps per retraining). Highway: BC at {list(R.hw_bc_demos)} demonstrations "
        f"({R.hw_steps} steps), DAgger/HG-DAgger from {R.hw_demos} demonstrations, {R.n_rounds} rounds x "
        f"{R.hw_episodes} episodes, {R.hw_eval} evaluation episodes per point. Time: C5 {t5:.0f} s, "
        f"C6/C7 {t67:.0f} s.", "",
        "### C5 per seed (mistakes at each horizon)", "", format_table(rows5, list(rows5[0]), markdown=True), "",
        "### C6/C7 per seed (expert labels: success after each training)", "",
        format_table(rows6, list(rows6[0]), markdown=True), "",
        *[f"![{f.stem}]({f.name})" for f in figures], ""]))
    return [c5, c6, c7]


EXPERIMENTS = {"compounding_and_dagger": (compounding_and_dagger, ("C5", "C6", "C7"))}
