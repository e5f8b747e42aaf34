"""Notebook 01's experiment: MSE behavior cloning on one demonstrator against many.

Claims C1 (one demonstrator succeeds, many fail), C1b (a 4x wider network
fails the same way) on ObstacleAvoid, and C1-Highway (the same on the
lecture's own example). The training loop and the loss are the exercise
functions of notebook 01 (``fit``, ``mse_bc_loss``), from ``--impl``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from course_il.evaluate import eval_seed, fmt_counts, fork_split, pooled
from course_il.reproduce import Claim, Context, fmt_per_seed, fmt_rate, fmt_worst, head_row
from course_il.train_heads import HeadRuns, train_and_evaluate

OBSTACLE = "course_il/ObstacleAvoid-v0"
HIGHWAY = "course_il/Highway-v0"
NOTEBOOK = "01_behavior_cloning"

GOALS = {
    "C1": "MSE BC trained on one demonstrator succeeds (>= 90 %); trained on many demonstrators it averages "
          "the modes and fails (<= 30 %)",
    "C1b": "a 4x wider network trained on many demonstrators still fails (<= 30 %): network expressivity is "
           "not distribution expressivity",
    "C1-Highway": "on Highway, MSE BC on one demonstrator succeeds (>= 90 %), on many demonstrators it fails "
                  "(<= 30 %), while every expert style succeeds (100 %)",
}


@dataclass
class Setting:
    """One dataset and network of the experiment."""

    name: str
    env_id: str
    mix: str
    hidden_factor: int = 1


@dataclass
class Runs:
    setting: Setting
    heads: HeadRuns
    """per seed: the record (seed, successes, episodes, final_loss, modes, end_reasons, train_s, ms_per_action),
    the trained policy with its demos, and the evaluation with its trajectories"""

    @property
    def runs(self) -> list[dict]:
        return self.heads.runs()


def mse_runs(ctx: Context, env_id: str, mix: str, recipe, notebook: str = NOTEBOOK) -> HeadRuns:
    """One MSE policy per training seed, trained with notebook 01's ``fit``/``mse_bc_loss`` on ``mix`` demos,
    each evaluated in a batch."""
    from course_il.experts import mixes
    from course_il.train import train_bc

    ex = ctx.exercises(notebook)
    return train_and_evaluate(env_id, lambda seed: train_bc(env_id, mixes(env_id)[mix], ex.fit, ex.mse_bc_loss,
                                                            recipe, seed=seed), recipe.train_seeds, recipe.n_eval)


def setting_runs(ctx: Context, setting: Setting) -> Runs:
    recipe = ctx.recipe.replace(hidden=ctx.recipe.hidden * setting.hidden_factor)
    return Runs(setting, mse_runs(ctx, setting.env_id, setting.mix, recipe))


def fmt_split(split: list[dict[str, int]]) -> str:
    return " ".join(f"{d['L']}L/{d['R']}R" for d in split) or "no fork reached"


def _per_seed_table(r: Runs, obstacle: bool) -> str:
    from course_il.evaluate import format_table

    rows = []
    for run in r.runs:
        row = {"seed": run["seed"], "success": f"{100 * run['successes'] / run['episodes']:.0f}%",
               "final loss": f"{run['final_loss']:.4f}",
               "end reasons": fmt_counts(run["end_reasons"])}
        if obstacle:
            row["sides per fork (L/R)"] = fmt_split(fork_split(r.heads.result(run["seed"]).trajectories))
        else:
            row["modes"] = fmt_counts(run["modes"])
        rows.append(row)
    return format_table(rows, list(rows[0]), markdown=True)


def _worst_story(r: Runs, result: dict) -> str:
    """What the worst seed's policy did, in words (from its per-fork side split and end reasons)."""
    seed = result["worst_seed"]
    res = r.heads.result(seed)
    ends = fmt_counts(res.end_reasons)
    if r.setting.env_id != OBSTACLE:
        modes = fmt_counts(res.mode_counts)
        return f"seed {seed}: {100 * res.success_rate:.0f}% success; modes {modes}; ends {ends}."
    split = fork_split(res.trajectories)
    one_sided = [i + 1 for i, d in enumerate(split) if d["L"] + d["R"] > 0 and min(d["L"], d["R"]) == 0]
    story = f"seed {seed}: {100 * res.success_rate:.0f}% success; ends {ends}; sides per fork {fmt_split(split)}"
    if one_sided and len(one_sided) == len(split):
        story += " — it committed to one side at every fork it reached"
    return story + "."


def bc_mode_averaging(ctx: Context) -> list[Claim]:
    settings = [Setting("one demonstrator", OBSTACLE, "one"), Setting("many demonstrators", OBSTACLE, "many"),
                Setting("many, 4x width", OBSTACLE, "many", hidden_factor=4)]
    results = {s.name: setting_runs(ctx, s) for s in settings}
    one = pooled(results["one demonstrator"].runs)
    many = pooled(results["many demonstrators"].runs, high=True)
    wide = pooled(results["many, 4x width"].runs, high=True)
    rates = {"one demonstrator": one, "many demonstrators": many, "many, 4x width": wide}
    for name, r in results.items():
        rates[name]["final_loss"] = [x["final_loss"] for x in r.runs]
        ctx.heads.append(head_row(f"MSE{' (4x width)' if r.setting.hidden_factor > 1 else ''}", OBSTACLE,
                                  r.setting.mix, rates[name], runs=r.runs))
    for name in ("many demonstrators", "many, 4x width"):
        r = results[name]
        rates[name]["worst_seed_fork_sides"] = fork_split(r.heads.result(rates[name]["worst_seed"]).trajectories)
    figures = _figures(ctx, results)
    p = ctx.recipe
    section = [
        "## C1 / C1b: MSE behavior cloning averages the modes", "",
        f"ObstacleAvoid, MSE loss: {p.describe()}. For the many-demonstrator settings the *worst* seed is the "
        "one with the highest success (the claim is that they fail).", "",
    ]
    from course_il.evaluate import format_table

    rows = [{"setting": name, "success [95% CI]": fmt_rate(rates[name]), "worst seed": fmt_worst(rates[name]),
             "per seed": fmt_per_seed(rates[name])} for name in rates]
    section += [format_table(rows, list(rows[0]), markdown=True), ""]
    for name, r in results.items():
        section += [f"### {name}: per seed", "", _per_seed_table(r, True), "",
                    f"Worst seed — {_worst_story(r, rates[name])}", ""]
    section += [f"![{f.stem}]({f.name})" for f in figures]
    ctx.sections.append("\n".join(section) + "\n")
    return [
        Claim("C1", GOALS["C1"], {"one_demonstrator": one, "many_demonstrators": many},
              one["rate"] >= 0.90 and many["rate"] <= 0.30,
              f"one {fmt_rate(one)} (worst {fmt_worst(one)}) vs many {fmt_rate(many)} (worst {fmt_worst(many)})",
              points_right=many["ci95"][1] < one["ci95"][0]),
        Claim("C1b", GOALS["C1b"], {"many_demonstrators_4x_width": wide}, wide["rate"] <= 0.30,
              f"4x width {fmt_rate(wide)} (worst {fmt_worst(wide)})", points_right=wide["ci95"][1] < one["ci95"][0]),
    ]


def bc_highway(ctx: Context) -> list[Claim]:
    from course_il.evaluate import evaluate, format_table
    from course_il.experts import styles

    experts = {}
    for style in styles(HIGHWAY):
        res = evaluate(HIGHWAY, _StyleAgent(style), n_episodes=ctx.recipe.n_eval, seed=eval_seed(0))
        experts[style] = {"successes": res.n_success, "episodes": res.n_episodes}
    results = {name: setting_runs(ctx, Setting(name, HIGHWAY, mix))
               for name, mix in (("one demonstrator", "one"), ("many demonstrators", "many"))}
    one = pooled(results["one demonstrator"].runs)
    many = pooled(results["many demonstrators"].runs, high=True)
    for name, r, res in (("one", results["one demonstrator"], one), ("many", results["many demonstrators"], many)):
        ctx.heads.append(head_row("MSE", HIGHWAY, name, res, runs=r.runs))
    experts_ok = all(e["successes"] == e["episodes"] for e in experts.values())
    rows = [{"setting": n, "success [95% CI]": fmt_rate(x), "worst seed": fmt_worst(x), "per seed": fmt_per_seed(x)}
            for n, x in (("one demonstrator", one), ("many demonstrators", many))]
    section = ["## C1-Highway: the same averaging on the lecture's own example", "",
               f"Highway, MSE loss: {ctx.recipe.describe()}. Expert styles: "
               + ", ".join(f"{s} {e['successes']}/{e['episodes']}" for s, e in experts.items()) + ".", "",
               format_table(rows, list(rows[0]), markdown=True), ""]
    for name, r in results.items():
        section += [f"### {name}: per seed", "", _per_seed_table(r, False), ""]
    ctx.sections.append("\n".join(section) + "\n")
    return [Claim("C1-Highway", GOALS["C1-Highway"],
                  {"one_demonstrator": one, "many_demonstrators": many, "experts": experts},
                  one["rate"] >= 0.90 and many["rate"] <= 0.30 and experts_ok,
                  f"one {fmt_rate(one)} (worst {fmt_worst(one)}) vs many {fmt_rate(many)} (worst {fmt_worst(many)}); "
                  f"experts {'all 100%' if experts_ok else 'NOT all 100%'}",
                  points_right=experts_ok and many["ci95"][1] < one["ci95"][0])]


class _StyleAgent:
    """A scripted expert of one style, acting through its batched ``label`` (so it evaluates in a batch)."""

    def __init__(self, style: str):
        import gymnasium as gym

        from course_il.experts import make_expert

        self.style = style
        self.expert = make_expert(gym.make(HIGHWAY), style)

    def reset(self, seed: int | None = None) -> None:
        self.expert.reset(seed)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.expert.act(obs)

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(self.expert.label(obs), dtype=np.float32)


def _figures(ctx: Context, results: dict[str, Runs]) -> list:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from course_il.viz import plot_trajectories
    from course_il.viz.action_field import plot_action_field
    from course_il.viz.plots import figure_for

    first = ctx.recipe.train_seeds[0]
    paths = []
    fig, axes = figure_for(OBSTACLE, rows=2, width=12)  # panels sized to the map: no empty bands
    for ax, name in zip(axes, ("one demonstrator", "many demonstrators")):
        trained = results[name].heads.trained[first]
        plot_action_field(OBSTACLE, trained.policy, trained.demos, ax=ax)
        ax.set_title(f"MSE policy, {name} (seed {first}): action field over the demos")
    path = ctx.figure("c1_action_field")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    paths.append(path)

    fig, axes = figure_for(OBSTACLE, rows=3, width=12)
    for ax, name in zip(axes, ("one demonstrator", "many demonstrators", "many, 4x width")):
        res = results[name].heads.result(first)
        plot_trajectories(OBSTACLE, res.trajectories[:30], ax=ax, color_by="end_reason")
        ax.set_title(f"{name} (seed {first}): {100 * res.success_rate:.0f}% success")
    path = ctx.figure("c1_rollouts")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    paths.append(path)
    return paths


EXPERIMENTS = {
    "bc_mode_averaging": (bc_mode_averaging, ("C1", "C1b")),
    "bc_highway": (bc_highway, ("C1-Highway",)),
}
