"""Reproduce the lecture's claims: the kit's main job (``make demo``).

Each *experiment* runs with the exercise functions loaded from a folder of
notebooks — ``solutions/`` by default (the reference), or a student's
``notebooks/`` (``--impl``) — and returns *claims*: a goal in words, the
measured numbers with 95 % intervals, and whether the claim holds (``None``
when it could not run, with the reason). The claims go to a terminal table,
``results/report.md`` (with figures and the per-seed numbers) and, with
``--json``, to a file ``{"claims": {id: {"goal", "measured", "holds"}}}``.

Experiments live in :mod:`course_il.experiments`, one module per notebook.
Every claim is measured over the recipe's training seeds (at least five in
the full profile) and reports the pooled rate with its 95 % interval *and* the
worst seed; ``--seeds 10,11,12,13,14`` reruns everything on seeds nobody tuned
on. The heads table (one row per policy head and dataset) collects what the
head experiments measure, so MSE, GMM, binned and diffusion heads sit side by side.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from course_il.evaluate import format_table, wilson_interval
from course_il.recipe import Recipe, profile

HEADS_COLUMNS = ["head", "env", "data", "success [95% CI]", "worst seed", "modes", "train s", "ms/action"]


@dataclass
class Claim:
    id: str
    goal: str
    measured: dict
    holds: bool | None
    """None: the claim did not run (``measured["error"]`` says why)"""
    summary: str
    """one line for the terminal table"""


@dataclass
class Context:
    """What an experiment gets: where the implementations are, the budget, where its output goes."""

    impl: Path
    recipe: Recipe
    """the profile's budget, with ``--seeds`` applied to ``train_seeds``"""
    out_dir: Path
    fast: bool = False
    sections: list[str] = field(default_factory=list)
    """markdown sections of the report, in order"""
    heads: list[dict] = field(default_factory=list)
    """rows of the heads table (``HEADS_COLUMNS``): see :func:`head_row`"""
    _exercises: dict = field(default_factory=dict)

    @property
    def seeds(self) -> tuple[int, ...]:
        return self.recipe.train_seeds

    def exercises(self, notebook: str):
        """The exercise functions of ``<impl>/<notebook>.ipynb`` (loaded once)."""
        from course_il.exercises import load

        if notebook not in self._exercises:
            self._exercises[notebook] = load(self.impl / f"{notebook}.ipynb")
        return self._exercises[notebook]

    def figure(self, name: str) -> Path:
        """The path of a figure of the report (``results/<name>.png``)."""
        return self.out_dir / f"{name}.png"


# ------------------------------------------------------------------ numbers


def rate(successes: int, n: int) -> dict:
    """A success rate with its 95 % Wilson interval, as plain data."""
    lo, hi = wilson_interval(successes, n)
    return {"rate": successes / n if n else float("nan"), "ci95": [lo, hi], "successes": successes, "episodes": n}


def pooled(runs: Sequence[dict]) -> dict:
    """Pool per-seed runs ``{"seed", "successes", "episodes", ...}`` into one rate with its interval,
    the per-seed rates and the worst seed (``worst_seed``, ``worst_seed_rate``)."""
    if not runs:
        raise ValueError("pooled() needs at least one run")
    r = rate(sum(int(x["successes"]) for x in runs), sum(int(x["episodes"]) for x in runs))
    per_seed = [{"seed": int(x["seed"]), "rate": x["successes"] / x["episodes"]} for x in runs]
    worst = min(per_seed, key=lambda s: s["rate"])
    r.update(per_seed=per_seed, worst_seed=worst["seed"], worst_seed_rate=worst["rate"])
    return r


def pooled_high(runs: Sequence[dict]) -> dict:
    """Like :func:`pooled`, for a claim that a rate stays *low*: the worst seed is the highest one."""
    r = pooled(runs)
    worst = max(r["per_seed"], key=lambda s: s["rate"])
    r.update(worst_seed=worst["seed"], worst_seed_rate=worst["rate"])
    return r


def fmt_rate(r: dict) -> str:
    return f"{100 * r['rate']:.0f}% [{100 * r['ci95'][0]:.0f}, {100 * r['ci95'][1]:.0f}]"


def fmt_worst(r: dict) -> str:
    return f"{100 * r['worst_seed_rate']:.0f}% (seed {r['worst_seed']})"


def fmt_per_seed(r: dict) -> str:
    return " ".join(f"{100 * s['rate']:.0f}%" for s in r["per_seed"])


def head_row(head: str, env: str, data: str, result: dict, *, modes: str = "", train_s: float | None = None,
             ms_per_action: float | None = None) -> dict:
    """One row of the heads table from a :func:`pooled` result."""
    return {"head": head, "env": env.split("/")[-1].removesuffix("-v0"), "data": data,
            "success [95% CI]": fmt_rate(result), "worst seed": fmt_worst(result), "modes": modes,
            "train s": None if train_s is None else round(train_s, 1),
            "ms/action": None if ms_per_action is None else round(ms_per_action, 3)}


def eval_seed(train_seed: int) -> int:
    """The evaluation seed of the policy trained with ``train_seed``: apart from every collection seed."""
    return 100_000 + 1000 * int(train_seed)


# ------------------------------------------------------------------ registry

Experiment = Callable[[Context], list[Claim]]


def registry() -> tuple[dict[str, Experiment], dict[str, tuple[str, ...]], dict[str, str]]:
    """(experiments by name, the claims each decides, the goal of each claim) from :mod:`course_il.experiments`."""
    from course_il.experiments import modules

    experiments: dict[str, Experiment] = {}
    claims: dict[str, tuple[str, ...]] = {}
    goals: dict[str, str] = {}
    for module in modules():
        for name, (fn, ids) in module.EXPERIMENTS.items():
            experiments[name], claims[name] = fn, tuple(ids)
        goals.update(module.GOALS)
    return experiments, claims, goals


def _not_run(ids: Sequence[str], goals: dict[str, str], reason: str) -> list[Claim]:
    return [Claim(cid, goals.get(cid, ""), {"error": reason}, None, f"not run: {reason}") for cid in ids]


def _holds_word(holds: bool | None) -> str:
    return "not run" if holds is None else ("yes" if holds else "NO")


def reproduce(impl: str | Path | None = None, out_dir: str | Path = "results", fast: bool = False,
              json_path: str | Path | None = None, only: list[str] | None = None,
              tour: bool = True, seeds: Sequence[int] | None = None) -> list[Claim]:
    """Run the experiments, print the claims table, write the report (and JSON).

    ``impl=None``: ``solutions/`` when it exists (an instructor's copy), else the
    student's ``notebooks/`` — and it says which.
    """
    import torch

    from course_il.exercises import ExerciseLoadError, student_line

    torch.set_num_threads(1)  # small MLPs: one thread is fastest and never stalls a neighbour
    if impl is None:
        impl = Path("solutions") if Path("solutions").is_dir() else Path("notebooks")
        print(f"implementations: {impl}/" + ("" if impl.name == "solutions" else
              " (your own code: there is no solutions/ folder here)"))
    impl, out_dir = Path(impl), Path(out_dir)
    if not impl.is_dir():
        raise FileNotFoundError(f"--impl {impl} is not a folder of notebooks (expected e.g. solutions/ or notebooks/)")
    out_dir.mkdir(parents=True, exist_ok=True)
    if json_path is not None:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
    recipe = profile(fast)
    if seeds is not None:
        recipe = recipe.with_seeds(seeds)
    ctx = Context(impl=impl, recipe=recipe, out_dir=out_dir, fast=fast)
    experiments, experiment_claims, goals = registry()
    started = time.perf_counter()

    if tour:
        from course_il.tour import TABLE_COLUMNS, expert_tour

        print("== Expert tour: the environments and their demonstrators ==")
        tour_rows = expert_tour(out_dir=out_dir, fast=fast)
        ctx.sections.append("## The environments and their scripted experts\n\n"
                            + format_table(tour_rows, TABLE_COLUMNS, markdown=True) + "\n\n"
                            + "\n".join(f"![{p.stem}]({p.name})" for p in sorted(out_dir.glob("tour_*.png"))) + "\n")

    claims: list[Claim] = []
    for name, experiment in experiments.items():
        if only and name not in only:
            continue
        print(f"== {name} ({recipe.name} profile, seeds {','.join(map(str, recipe.train_seeds))}, "
              f"implementations from {impl}/) ==", flush=True)
        ids = experiment_claims[name]
        try:
            claims += experiment(ctx)
        except ExerciseLoadError as exc:
            reason = str(exc).splitlines()[0]
            print(f"  not run: {reason}")
            claims += _not_run(ids, goals, reason)
        except NotImplementedError as exc:
            reason = f"{exc or 'an exercise is not done yet'} (NotImplementedError): complete the exercise in {impl}/ first"
            print(f"  not run: {reason}")
            claims += _not_run(ids, goals, reason)
        except Exception as exc:  # a bug in the implementations under test must not stop the other experiments
            where = student_line(exc)
            reason = f"{type(exc).__name__}: {exc}" + (f" in {where.notebook}, {where.location}: {where.line.strip()}" if where else "")
            print(f"  not run: {reason}")
            claims += _not_run(ids, goals, reason)
    elapsed = time.perf_counter() - started

    ran = [c for c in claims if c.holds is not None]
    not_run = len(claims) - len(ran)
    rows = [{"claim": c.id, "holds": _holds_word(c.holds), "measured (95% CI)": c.summary} for c in claims]
    print()
    print(format_table(rows, ["claim", "holds", "measured (95% CI)"]))
    for c in claims:
        print(f"  {c.id}: {c.goal}")
    if ctx.heads:
        print()
        print(format_table(ctx.heads, HEADS_COLUMNS))
    tally = f"{sum(bool(c.holds) for c in ran)}/{len(ran)} claims that ran hold" + (f", {not_run} not run" if not_run else "")
    print(f"\n{tally} ({recipe.name} profile, {elapsed:.0f} s); report: {out_dir / 'report.md'}")

    report = ["# course_il: the lecture's claims, reproduced", "",
              f"Implementations: `{impl}/`. Profile: {recipe.name} ({recipe.describe()}). "
              f"Training seeds: {', '.join(map(str, recipe.train_seeds))}. Time: {elapsed:.0f} s. {tally}.", "",
              format_table([{"claim": c.id, "goal": c.goal, "measured (95% CI)": c.summary,
                             "holds": {None: "not run", True: "yes", False: "**no**"}[c.holds]} for c in claims],
                           ["claim", "goal", "measured (95% CI)", "holds"], markdown=True), ""]
    if ctx.heads:
        report += ["## Policy heads side by side", "",
                   "Success pooled over the training seeds with its 95 % Wilson interval, the worst seed, "
                   "the modes the episodes took, training seconds per seed and milliseconds per action "
                   "(batched evaluation, per episode and step).", "",
                   format_table(ctx.heads, HEADS_COLUMNS, markdown=True), ""]
    report += ctx.sections
    (out_dir / "report.md").write_text("\n".join(report) + "\n")
    if json_path is not None:
        payload = {"profile": recipe.name, "impl": str(impl), "seeds": list(recipe.train_seeds),
                   "seconds": round(elapsed, 1), "heads": ctx.heads,
                   "claims": {c.id: {"goal": c.goal, "measured": c.measured, "holds": c.holds} for c in claims}}
        Path(json_path).write_text(json.dumps(payload, indent=2, default=_json_default) + "\n")
    return claims


def _json_default(value: Any) -> Any:
    import numpy as np

    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


__all__ = ["Claim", "Context", "HEADS_COLUMNS", "eval_seed", "fmt_rate", "fmt_worst", "head_row", "pooled",
           "pooled_high", "rate", "registry", "reproduce"]
