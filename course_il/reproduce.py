"""Reproduce the lecture's claims: the kit's main job (``make demo``).

Each *experiment* runs with the exercise functions loaded from a folder of
notebooks — ``solutions/`` by default (the reference), or a student's
``notebooks/`` (``--impl``) — and returns *claims*: a goal in words, the
measured numbers with 95 % intervals, and whether the claim holds. The claims
go to a terminal table, ``results/report.md`` (with figures) and, with
``--json``, to a file ``{"claims": {id: {"goal", "measured", "holds"}}}``.

Later notebooks add their experiments to ``EXPERIMENTS``.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from course_il.evaluate import format_table, wilson_interval

OBSTACLE = "course_il/ObstacleAvoid-v0"


@dataclass(frozen=True)
class Profile:
    """How much data, training and evaluation an experiment spends."""

    name: str
    n_demos: int
    """demonstration episodes per dataset"""
    n_steps: int
    """gradient steps per training run"""
    batch_size: int
    lr: float
    train_seeds: tuple[int, ...]
    """one training run (data, init, minibatches) per seed"""
    n_eval: int
    """evaluation episodes per trained policy"""


FULL = Profile("full", n_demos=100, n_steps=3000, batch_size=256, lr=1e-3, train_seeds=(0, 1, 2), n_eval=100)
FAST = Profile("fast", n_demos=40, n_steps=1500, batch_size=256, lr=1e-3, train_seeds=(0, 1, 2), n_eval=40)


GOALS = {
    "C1": "MSE BC trained on one demonstrator succeeds (>= 90 %); trained on many demonstrators it averages "
          "the modes and fails (<= 30 %)",
    "C1b": "a 4x wider network trained on many demonstrators still fails (<= 30 %): network expressivity is "
           "not distribution expressivity",
}


@dataclass
class Claim:
    id: str
    goal: str
    measured: dict
    holds: bool
    summary: str
    """one line for the terminal table"""


@dataclass
class Context:
    impl: Path
    profile: Profile
    out_dir: Path
    sections: list[str] = field(default_factory=list)
    """markdown sections of the report, in order"""
    _exercises: dict = field(default_factory=dict)

    def exercises(self, notebook: str):
        """The exercise functions of ``<impl>/<notebook>.ipynb`` (loaded once)."""
        from course_il.exercises import load

        if notebook not in self._exercises:
            path = self.impl / f"{notebook}.ipynb"
            self._exercises[notebook] = load(path)
        return self._exercises[notebook]


def rate(successes: int, n: int) -> dict:
    """A success rate with its 95 % Wilson interval, as plain data."""
    lo, hi = wilson_interval(successes, n)
    return {"rate": successes / n if n else float("nan"), "ci95": [lo, hi], "successes": successes, "episodes": n}


def fmt_rate(r: dict) -> str:
    return f"{100 * r['rate']:.0f}% [{100 * r['ci95'][0]:.0f}, {100 * r['ci95'][1]:.0f}]"


# --------------------------------------------------------------------------------------
# Experiment 1 (notebook 01): MSE behavior cloning, one demonstrator vs many
# --------------------------------------------------------------------------------------


def bc_mode_averaging(ctx: Context) -> list[Claim]:
    from course_il.evaluate import evaluate
    from course_il.experts import mixes
    from course_il.policies import TorchAgent
    from course_il.train import train_bc

    p = ctx.profile
    settings = {"one demonstrator": ("one", 64), "many demonstrators": ("many", 64), "many, 4x width": ("many", 256)}
    runs: dict[str, list] = {name: [] for name in settings}
    keep: dict[str, object] = {}
    ex = ctx.exercises("01_behavior_cloning")
    for name, (mix, hidden) in settings.items():
        for seed in p.train_seeds:
            trained = train_bc(OBSTACLE, mixes(OBSTACLE)[mix], ex.fit, ex.mse_bc_loss, n_demos=p.n_demos,
                               n_steps=p.n_steps, seed=seed, hidden=hidden, batch_size=p.batch_size, lr=p.lr)
            policy, demos, losses = trained.policy, trained.demos, trained.losses
            res = evaluate(OBSTACLE, TorchAgent(policy), n_episodes=p.n_eval, seed=100_000 + 1000 * seed,
                           keep_trajectories=(seed == p.train_seeds[0]))
            runs[name].append({"seed": seed, "successes": res.n_success,
                               "episodes": res.n_episodes, "final_loss": float(np.mean(losses[-50:])),
                               "modes": dict(res.mode_counts), "end_reasons": dict(res.end_reasons)})
            if seed == p.train_seeds[0]:
                keep[name] = (policy, demos, res)

    def pooled(name: str) -> dict:
        r = rate(sum(x["successes"] for x in runs[name]), sum(x["episodes"] for x in runs[name]))
        r["per_seed"] = [x["successes"] / x["episodes"] for x in runs[name]]
        r["final_loss"] = [x["final_loss"] for x in runs[name]]
        return r

    rates = {name: pooled(name) for name in settings}
    one, many, wide = rates["one demonstrator"], rates["many demonstrators"], rates["many, 4x width"]
    figures = _bc_figures(ctx, keep)
    rows = [{"setting": name, "success [95% CI]": fmt_rate(rates[name]),
             "per seed": " ".join(f"{100 * s:.0f}%" for s in rates[name]["per_seed"]),
             "end reasons": ", ".join(f"{k} {v}" for k, v in sorted(_sum_counts(runs[name], "end_reasons").items()))}
            for name in settings]
    ctx.sections.append(
        "## C1 / C1b: MSE behavior cloning averages the modes\n\n"
        f"ObstacleAvoid, {p.n_demos} demonstrations per dataset, MSE loss, {p.n_steps} Adam steps, "
        f"{len(p.train_seeds)} training seeds x {p.n_eval} evaluation episodes each.\n\n"
        + format_table(rows, list(rows[0]), markdown=True) + "\n\n" + "\n".join(f"![{f.stem}]({f.name})" for f in figures) + "\n"
    )
    return [
        Claim("C1", GOALS["C1"],
              {"one_demonstrator": one, "many_demonstrators": many},
              one["rate"] >= 0.90 and many["rate"] <= 0.30,
              f"one {fmt_rate(one)} vs many {fmt_rate(many)}"),
        Claim("C1b", GOALS["C1b"],
              {"many_demonstrators_4x_width": wide},
              wide["rate"] <= 0.30,
              f"4x width {fmt_rate(wide)}"),
    ]


def _sum_counts(runs: list[dict], key: str) -> dict:
    total: dict[str, int] = {}
    for r in runs:
        for k, v in r[key].items():
            total[k] = total.get(k, 0) + v
    return total


def _bc_figures(ctx: Context, keep: dict) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from course_il.viz import plot_trajectories
    from course_il.viz.action_field import plot_action_field

    paths = []
    fig, axes = plt.subplots(2, 1, figsize=(12, 6.4), constrained_layout=True)
    for ax, name in zip(axes, ("one demonstrator", "many demonstrators")):
        policy, demos, _ = keep[name]
        plot_action_field(OBSTACLE, policy, demos, ax=ax)
        ax.set_title(f"MSE policy, {name}: action field over the demos")
    path = ctx.out_dir / "c1_action_field.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    paths.append(path)

    fig, axes = plt.subplots(3, 1, figsize=(12, 9), constrained_layout=True)
    for ax, name in zip(axes, ("one demonstrator", "many demonstrators", "many, 4x width")):
        _, _, res = keep[name]
        plot_trajectories(OBSTACLE, res.trajectories[:30], ax=ax, color_by="end_reason")
        ax.set_title(f"{name}: {100 * res.success_rate:.0f}% success")
    path = ctx.out_dir / "c1_rollouts.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    paths.append(path)
    return paths


# --------------------------------------------------------------------------------------

Experiment = Callable[[Context], list[Claim]]
EXPERIMENTS: dict[str, Experiment] = {"bc_mode_averaging": bc_mode_averaging}
# the claims each experiment decides: listed even when an experiment cannot run
EXPERIMENT_CLAIMS: dict[str, tuple[str, ...]] = {"bc_mode_averaging": ("C1", "C1b")}


def _not_run(name: str, reason: str) -> list[Claim]:
    return [Claim(cid, GOALS[cid], {"error": reason}, False, f"not run: {reason}") for cid in EXPERIMENT_CLAIMS[name]]


def reproduce(impl: str | Path = "solutions", out_dir: str | Path = "results", fast: bool = False,
              json_path: str | Path | None = None, only: list[str] | None = None,
              tour: bool = True) -> list[Claim]:
    """Run the experiments, print the claims table, write the report (and JSON)."""
    import torch

    from course_il.exercises import ExerciseLoadError, student_line

    torch.set_num_threads(1)  # small MLPs: one thread is fastest and never stalls a neighbour
    impl, out_dir = Path(impl), Path(out_dir)
    if not impl.is_dir():
        raise FileNotFoundError(f"--impl {impl} is not a folder of notebooks (expected e.g. solutions/ or notebooks/)")
    out_dir.mkdir(parents=True, exist_ok=True)
    if json_path is not None:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
    profile = FAST if fast else FULL
    ctx = Context(impl=impl, profile=profile, out_dir=out_dir)
    started = time.perf_counter()

    if tour:
        from course_il.tour import TABLE_COLUMNS, expert_tour

        print("== Expert tour: the environments and their demonstrators ==")
        tour_rows = expert_tour(out_dir=out_dir, fast=fast)
        ctx.sections.append("## The environments and their scripted experts\n\n"
                            + format_table(tour_rows, TABLE_COLUMNS, markdown=True) + "\n\n"
                            + "\n".join(f"![{p.stem}]({p.name})" for p in sorted(out_dir.glob("tour_*.png"))) + "\n")

    claims: list[Claim] = []
    for name, experiment in EXPERIMENTS.items():
        if only and name not in only:
            continue
        print(f"== {name} ({profile.name} profile, implementations from {impl}/) ==", flush=True)
        try:
            claims += experiment(ctx)
        except ExerciseLoadError as exc:
            print(f"  not run: {exc}")
            claims += _not_run(name, str(exc).splitlines()[0])
        except NotImplementedError as exc:
            reason = f"{exc or 'an exercise is not done yet'} (NotImplementedError): complete the exercise in {impl}/ first"
            print(f"  not run: {reason}")
            claims += _not_run(name, reason)
        except Exception as exc:  # a bug in the implementations under test must not stop the other experiments
            where = student_line(exc)
            reason = f"{type(exc).__name__}: {exc}" + (f" in {where.notebook}, {where.location}: {where.line.strip()}" if where else "")
            print(f"  not run: {reason}")
            claims += _not_run(name, reason)
    elapsed = time.perf_counter() - started

    rows = [{"claim": c.id, "holds": "yes" if c.holds else "NO", "measured (95% CI)": c.summary} for c in claims]
    print()
    print(format_table(rows, ["claim", "holds", "measured (95% CI)"]))
    for c in claims:
        print(f"  {c.id}: {c.goal}")
    print(f"\n{sum(c.holds for c in claims)}/{len(claims)} claims hold ({profile.name} profile, {elapsed:.0f} s); "
          f"report: {out_dir / 'report.md'}")

    report = ["# course_il: the lecture's claims, reproduced", "",
              f"Implementations: `{impl}/`. Profile: {profile.name}. Time: {elapsed:.0f} s.", "",
              format_table([{"claim": c.id, "goal": c.goal, "measured (95% CI)": c.summary,
                             "holds": "yes" if c.holds else "**no**"} for c in claims],
                           ["claim", "goal", "measured (95% CI)", "holds"], markdown=True), ""] + ctx.sections
    (out_dir / "report.md").write_text("\n".join(report) + "\n")
    if json_path is not None:
        payload = {"profile": profile.name, "impl": str(impl), "seconds": round(elapsed, 1),
                   "claims": {c.id: {"goal": c.goal, "measured": c.measured, "holds": bool(c.holds)} for c in claims}}
        Path(json_path).write_text(json.dumps(payload, indent=2) + "\n")
    return claims


