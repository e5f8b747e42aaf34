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

from course_il.evaluate import format_table
from course_il.recipe import PROFILES, Recipe, profile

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
    points_right: bool | None = None
    """the measured numbers point the way the claim says (the expressive head above MSE, DAgger above
    behavior cloning), whether or not they reach its thresholds: what the fast profile can show"""


@dataclass
class Context:
    """What an experiment gets: where the implementations are, the budget, where its output goes."""

    impl: Path
    recipe: Recipe
    """the profile's budget, with ``--seeds`` applied to ``train_seeds``"""
    out_dir: Path
    profile: str = "full"
    """fast, default or full (:data:`course_il.recipe.PROFILES`): each head picks its recipe by it"""
    seeds_given: tuple[int, ...] | None = None
    """the training seeds of ``--seeds``, which every head then uses; None: each head's profile's own
    (:meth:`recipe_for`)"""
    shard_results: dict = field(default_factory=dict)
    """experiment -> {seed: plain data}: the seeds of a sharded experiment (``SHARDS``), run by other workers"""
    sections: list[str] = field(default_factory=list)
    """markdown sections of the report, in order"""
    heads: list[dict] = field(default_factory=list)
    """rows of the heads table (``HEADS_COLUMNS``): see :func:`head_row`"""
    _exercises: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.profile not in PROFILES:
            raise ValueError(f"unknown profile {self.profile!r}: use one of {', '.join(PROFILES)}")

    @property
    def fast(self) -> bool:
        """The fast profile: CI's, a quick look; its numbers point the way without reaching every threshold."""
        return self.profile == "fast"

    @property
    def seeds(self) -> tuple[int, ...]:
        return self.recipe.train_seeds

    def recipe_for(self, head: str) -> Recipe:
        """The budget of ``head`` (``course_il.recipe.HEADS``: gmm, binned, diffusion, pusht, dagger) in this
        run's profile, on ``--seeds`` when they were given, else on the head's own."""
        return profile(self.profile, head).with_seeds(self.seeds_given)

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


def fmt_rate(r: dict) -> str:
    return f"{100 * r['rate']:.0f}% [{100 * r['ci95'][0]:.0f}, {100 * r['ci95'][1]:.0f}]"


def fmt_worst(r: dict) -> str:
    return f"{100 * r['worst_seed_rate']:.0f}% (seed {r['worst_seed']})"


def fmt_per_seed(r: dict) -> str:
    return " ".join(f"{100 * s['rate']:.0f}%" for s in r["per_seed"])


def head_row(head: str, env: str, data: str, result: dict, *, runs: Sequence[dict] | None = None,
             modes: str | None = None, train_s: float | None = None, ms_per_action: float | None = None) -> dict:
    """One row of the heads table from a pooled result (:func:`course_il.evaluate.pooled`). Given the per-seed
    ``runs`` it came from, the modes are theirs summed and the seconds of training and milliseconds per action
    their means, unless given."""
    if runs is not None:
        import numpy as np

        from course_il.evaluate import counts

        modes = counts(runs) if modes is None else modes
        train_s = float(np.mean([r["train_s"] for r in runs])) if train_s is None else train_s
        ms_per_action = float(np.mean([r["ms_per_action"] for r in runs])) if ms_per_action is None else ms_per_action
    return {"head": head, "env": env.split("/")[-1].removesuffix("-v0"), "data": data,
            "success [95% CI]": fmt_rate(result), "worst seed": fmt_worst(result), "modes": modes or "",
            "train s": None if train_s is None else round(train_s, 1),
            "ms/action": None if ms_per_action is None else round(ms_per_action, 3)}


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


def shards() -> dict[str, tuple[Callable[[Context], Sequence[int]], Callable[[Context, int], dict]]]:
    """Experiments that can run one training seed per worker (each module's ``SHARDS``): name -> (its seeds
    for a context, one seed's plain data)."""
    from course_il.experiments import modules

    return {name: pair for module in modules() for name, pair in getattr(module, "SHARDS", {}).items()}


def not_in_fast() -> dict[str, str]:
    """Experiments the fast profile leaves out, with the reason (each module's ``NOT_IN_FAST``)."""
    from course_il.experiments import modules

    return {name: why for module in modules() for name, why in getattr(module, "NOT_IN_FAST", {}).items()}


def _not_run(ids: Sequence[str], goals: dict[str, str], reason: str) -> list[Claim]:
    return [Claim(cid, goals.get(cid, ""), {"error": reason}, None, f"not run: {reason}") for cid in ids]


def holds_word(claim: Claim, profile: str = "full") -> str:
    """The table's word for a claim: yes, NO, not run, or, in the fast profile, "indicative (fast profile)"
    for a claim whose numbers point the right way without reaching its thresholds."""
    if claim.holds is None:
        return "not run"
    if claim.holds:
        return "yes"
    return "indicative (fast profile)" if profile == "fast" and claim.points_right else "NO"


TOUR = "expert_tour"
"""the expert tour's name among the experiments' timings"""
JOB_GROUPS: tuple[tuple[str, ...], ...] = (("gmm_highway", "diffusion_heads", "diffusion_vs_gmm"),)
"""experiments that reuse each other's trained policies (in-process caches): one worker runs them in this order"""
COST_HINT = {"pusht_heads": 900.0, "diffusion_heads": 450.0, "binned_heads": 95.0, "diffusion_vs_gmm": 90.0,
             "gmm_obstacle": 90.0, "compounding_and_dagger": 75.0, "bc_mode_averaging": 70.0, "gmm_highway": 60.0,
             "bc_highway": 45.0, "expert_tour": 35.0}
"""CPU seconds of an experiment in the default profile (measured; 30 when not listed; a sharded one's are split
evenly over its seeds): the longest jobs start first"""


@dataclass
class Outcome:
    """What one experiment gave: its claims, its report sections and heads rows, its time and printed log."""

    name: str
    claims: list[Claim]
    sections: list[str]
    heads: list[dict]
    seconds: float
    """wall clock in its worker"""
    cpu_seconds: float = 0.0
    """CPU time of its worker process (what the experiment costs, whatever else the machine runs)"""
    log: str = ""
    shard: Any = None
    """a shard's (``name@seed``) plain data for its experiment"""
    parts: list = field(default_factory=list)
    """a sharded experiment's shards: (seed, seconds, CPU seconds) each, in their own workers"""


def _guarded(call: Callable[[], Any], impl: Path) -> tuple[Any, str | None]:
    """(what ``call()`` returns, None), or (None, the reason) when the implementations under test failed."""
    from course_il.exercises import ExerciseLoadError, ExerciseNotDone, student_line

    try:
        return call(), None
    except ExerciseLoadError as exc:
        return None, str(exc).splitlines()[0]
    except ExerciseNotDone as exc:
        shown = [f"`{n}`" for n in exc.names]
        listed = shown[0] if len(shown) == 1 else ", ".join(shown[:-1]) + " and " + shown[-1]
        return None, f"{listed} not done yet: complete {'it' if len(shown) == 1 else 'them'} in {impl}/ first"
    except NotImplementedError as exc:
        return None, f"{exc or 'an exercise is not done yet'} (NotImplementedError): complete the exercise in {impl}/ first"
    except Exception as exc:  # a bug in the implementations under test must not stop the other experiments
        where = student_line(exc)
        return None, f"{type(exc).__name__}: {exc}" + (f" in {where.notebook}, {where.location}: {where.line.strip()}"
                                                      if where else "")


def _run_experiment(name: str, ctx: Context, impl: Path) -> list[Claim]:
    """One experiment's claims; a failure in the implementations under test becomes "not run" claims."""
    experiments, experiment_claims, goals = registry()
    claims, reason = _guarded(lambda: experiments[name](ctx), impl)
    if reason is None:
        return claims
    print(f"  not run: {reason}")
    return _not_run(experiment_claims[name], goals, reason)


SHARD = "@"
"""``name@seed``: one training seed of a sharded experiment, as a job"""


def run_job(job: Sequence[str], impl: Path, recipe: Recipe, out_dir: Path, profile_name: str,
            capture: bool = False, seeds: tuple[int, ...] | None = None,
            shard_results: dict | None = None) -> list[Outcome]:
    """Run the experiments of ``job`` in order in this process (sharing one ``Context``, so loaded exercises
    and trained policies are reused); ``capture`` keeps what they print in each ``Outcome.log``. A
    ``name@seed`` runs that seed of a sharded experiment (its ``Outcome.shard``); ``shard_results`` hands an
    experiment the seeds other workers ran."""
    import contextlib
    import io

    import torch

    torch.set_num_threads(1)  # small MLPs: one thread is fastest and never stalls a neighbour
    ctx = Context(impl=impl, recipe=recipe, out_dir=out_dir, profile=profile_name, seeds_given=seeds,
                  shard_results=dict(shard_results or {}))
    outcomes = []
    for name in job:
        n_sections, n_heads = len(ctx.sections), len(ctx.heads)
        buffer = io.StringIO()
        started, cpu = time.perf_counter(), time.process_time()
        shard = None
        with contextlib.redirect_stdout(buffer) if capture else contextlib.nullcontext():
            if SHARD in name:
                base, seed = name.split(SHARD)
                print(f"== {base}, training seed {seed} ({profile_name} profile, implementations from {impl}/) ==",
                      flush=True)
                shard, reason = _guarded(lambda: shards()[base][1](ctx, int(seed)), impl)
                if reason is not None:
                    print(f"  not run: {reason}")
                    shard = {"error": reason}
                claims = []
            elif name == TOUR:
                from course_il.tour import TABLE_COLUMNS, expert_tour

                print("== Expert tour: the environments and their demonstrators ==", flush=True)
                tour_rows = expert_tour(out_dir=out_dir, fast=ctx.fast)
                ctx.sections.append("## The environments and their scripted experts\n\n"
                                    + format_table(tour_rows, TABLE_COLUMNS, markdown=True) + "\n\n"
                                    + "\n".join(f"![{p.stem}]({p.name})" for p in sorted(out_dir.glob("tour_*.png")))
                                    + "\n")
                claims: list[Claim] = []
            elif ctx.fast and name in not_in_fast():
                print(f"== {name}: not run in the fast profile: {not_in_fast()[name]} ==", flush=True)
                _, experiment_claims, goals = registry()
                claims = _not_run(experiment_claims[name], goals, f"not in the fast profile: {not_in_fast()[name]}")
            else:
                which = ",".join(map(str, seeds)) if seeds is not None else "of each head's recipe"
                print(f"== {name} ({profile_name} profile, seeds {which}, implementations from {impl}/) ==", flush=True)
                claims = _run_experiment(name, ctx, impl)
        outcomes.append(Outcome(name, claims, ctx.sections[n_sections:], ctx.heads[n_heads:],
                                time.perf_counter() - started, time.process_time() - cpu, buffer.getvalue(), shard))
    return outcomes


def _worker_init() -> None:
    import os

    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    os.environ["OMP_NUM_THREADS"] = "1"


def plan_jobs(names: Sequence[str], seeds_of: dict[str, Sequence[int]] | None = None) -> list[tuple[str, ...]]:
    """The experiments ``names`` as jobs for the workers, longest first: each of :data:`JOB_GROUPS`
    (its members among ``names``) is one job, an experiment of ``seeds_of`` (sharded: :func:`shards`) one
    job per training seed (``name@seed``), every other experiment a job of its own."""
    seeds_of = seeds_of or {}
    jobs, grouped = [], set()
    for group in JOB_GROUPS:
        members = tuple(n for n in group if n in names)
        if members:
            jobs.append(members)
            grouped.update(members)
    for n in names:
        if n in grouped:
            continue
        jobs += [(f"{n}{SHARD}{s}",) for s in seeds_of[n]] if n in seeds_of else [(n,)]

    def cost(name: str) -> float:
        base = name.split(SHARD)[0]
        return COST_HINT.get(base, 30.0) / (len(seeds_of[base]) if SHARD in name else 1)

    return sorted(jobs, key=lambda job: -sum(cost(n) for n in job))


def run_jobs(names: Sequence[str], impl: Path, recipe: Recipe, out_dir: Path, profile_name: str,
             jobs: int = 1, seeds: tuple[int, ...] | None = None) -> dict[str, Outcome]:
    """Every experiment of ``names``: in this process with ``jobs=1`` (printing as it goes), else in ``jobs``
    worker processes of one torch thread each, each experiment's log printed when it ends; a sharded
    experiment runs one seed per job, then pools them here."""
    planned: list[tuple[str, ...]] = []
    if jobs > 1:
        ctx = Context(impl=impl, recipe=recipe, out_dir=out_dir, profile=profile_name, seeds_given=seeds)
        seeds_of = {n: tuple(seeds_fn(ctx)) for n, (seeds_fn, _) in shards().items()
                    if n in names and not (ctx.fast and n in not_in_fast())}
        planned = plan_jobs(names, seeds_of)
    if len(planned) <= 1:  # one worker, or one job (one experiment whose seeds do not run apart): this process
        return {o.name: o for o in run_job(names, impl, recipe, out_dir, profile_name, seeds=seeds)}
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    outcomes: dict[str, Outcome] = {}
    pool = ProcessPoolExecutor(max_workers=min(jobs, len(planned)), mp_context=multiprocessing.get_context("spawn"),
                               initializer=_worker_init)
    try:
        futures = {pool.submit(run_job, job, impl, recipe, out_dir, profile_name, True, seeds): job for job in planned}
        print(f"running {len(names)} experiments as {len(planned)} jobs in {min(jobs, len(planned))} worker "
              "processes (one torch thread each); each one's output follows when it ends", flush=True)
        for future in as_completed(futures):
            for outcome in future.result():
                print(outcome.log.rstrip("\n"))
                print(f"   ({outcome.name}: {outcome.seconds:.0f} s, {outcome.cpu_seconds:.0f} s of CPU)", flush=True)
                outcomes[outcome.name] = outcome
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()
    for name, shard_seeds in seeds_of.items():  # pool each sharded experiment's seeds, here
        parts = [outcomes.pop(f"{name}{SHARD}{s}") for s in shard_seeds]
        failed = next((p.shard["error"] for p in parts if "error" in (p.shard or {})), None)
        if failed is None:
            combined = run_job([name], impl, recipe, out_dir, profile_name, True, seeds,
                               {name: {s: p.shard for s, p in zip(shard_seeds, parts)}})[0]
            print(combined.log.rstrip("\n"))
        else:  # its claims say why, as if it had run in one worker
            _, experiment_claims, goals = registry()
            combined = Outcome(name, _not_run(experiment_claims[name], goals, failed), [], [], 0.0)
        combined.parts = [(s, p.seconds, p.cpu_seconds) for s, p in zip(shard_seeds, parts)]
        combined.seconds += sum(p.seconds for p in parts)
        combined.cpu_seconds += sum(p.cpu_seconds for p in parts)
        outcomes[name] = combined
    return outcomes


def reproduce(impl: str | Path | None = None, out_dir: str | Path = "results", fast: bool = False,
              json_path: str | Path | None = None, only: list[str] | None = None,
              tour: bool = True, seeds: Sequence[int] | None = None, profile_name: str | None = None,
              jobs: int = 1) -> list[Claim]:
    """Run the experiments, print the claims table, write the report (and JSON).

    ``profile_name``: fast, default or full (``fast=True`` is "fast"; neither: "full"). ``jobs``: worker
    processes (one torch thread each) that run the experiments side by side.
    ``impl=None``: ``solutions/`` when it exists (an instructor's copy), else the
    student's ``notebooks/`` — and it says which.
    """
    import torch

    torch.set_num_threads(1)  # small MLPs: one thread is fastest and never stalls a neighbour
    kind = profile_name or ("fast" if fast else "full")
    if kind not in PROFILES:
        raise ValueError(f"unknown profile {kind!r}: use one of {', '.join(PROFILES)}")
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
    recipe = profile(kind)
    if seeds is not None:
        recipe = recipe.with_seeds(seeds)
    experiments, _, _ = registry()
    # the tour opens a whole run; --only runs just what it names (the tour too if it is named)
    names = ([TOUR] if tour and (not only or TOUR in only) else []) + [n for n in experiments if not only or n in only]
    started = time.perf_counter()
    outcomes = run_jobs(names, impl, recipe, out_dir, kind, jobs, None if seeds is None else tuple(seeds))
    elapsed = time.perf_counter() - started
    ordered = [outcomes[n] for n in names]  # the report in the registry's order, however the workers finished
    claims = [c for o in ordered for c in o.claims]
    heads = [row for o in ordered for row in o.heads]
    sections = [sec for o in ordered for sec in o.sections]

    ran = [c for c in claims if c.holds is not None]
    not_run = len(claims) - len(ran)
    rows = [{"claim": c.id, "holds": holds_word(c, kind), "measured (95% CI)": c.summary} for c in claims]
    print()
    print(format_table(rows, ["claim", "holds", "measured (95% CI)"]))
    for c in claims:
        print(f"  {c.id}: {c.goal}")
    if heads:
        print()
        print(format_table(heads, HEADS_COLUMNS))
    timing = [{"experiment": o.name, "seconds": round(o.seconds), "CPU s": round(o.cpu_seconds),
               "claims": ", ".join(c.id for c in o.claims) + (
                   f" (seeds in {len(o.parts)} jobs: " + ", ".join(f"{s}: {w:.0f} s" for s, w, _ in o.parts) + ")"
                   if o.parts else "")} for o in ordered]
    timing.append({"experiment": "total", "seconds": round(elapsed), "CPU s": round(sum(o.cpu_seconds for o in ordered)),
                   "claims": f"wall clock, {jobs} worker{'s' if jobs > 1 else ''}"})
    print("\nwhere the time goes (wall clock and CPU seconds per experiment, in its worker):")
    print(format_table(timing, ["experiment", "seconds", "CPU s", "claims"]))
    indicative = sum(holds_word(c, kind).startswith("indicative") for c in ran)
    tally = (f"{sum(bool(c.holds) for c in ran)}/{len(ran)} claims that ran hold"
             + (f", {indicative} indicative" if indicative else "") + (f", {not_run} not run" if not_run else ""))
    print(f"\n{tally} ({recipe.name} profile, {elapsed:.0f} s wall clock, {jobs} worker{'s' if jobs > 1 else ''}); "
          f"report: {out_dir / 'report.md'}")

    report = ["# course_il: the lecture's claims, reproduced", "",
              f"Implementations: `{impl}/`. Profile: {recipe.name} ({recipe.describe()}; each head's own budget "
              "is in its section). "
              f"Training seeds: {', '.join(map(str, recipe.train_seeds))}. Time: {elapsed:.0f} s. {tally}.", "",
              format_table([{"claim": c.id, "goal": c.goal, "measured (95% CI)": c.summary,
                             "holds": {"yes": "yes", "NO": "**no**"}.get(holds_word(c, kind), holds_word(c, kind))}
                            for c in claims],
                           ["claim", "goal", "measured (95% CI)", "holds"], markdown=True), ""]
    if heads:
        report += ["## Policy heads side by side", "",
                   "Success pooled over the training seeds with its 95 % Wilson interval, the worst seed, "
                   "the modes the episodes took, training seconds per seed and milliseconds per action "
                   "(batched evaluation, per episode and step).", "",
                   format_table(heads, HEADS_COLUMNS, markdown=True), ""]
    report += sections
    report += ["## Where the time goes", "", f"Wall clock {elapsed:.0f} s with {jobs} worker process(es); "
               "seconds per experiment in its worker:", "",
               format_table(timing, ["experiment", "seconds", "CPU s", "claims"], markdown=True), ""]
    (out_dir / "report.md").write_text("\n".join(report) + "\n")
    if json_path is not None:
        payload = {"profile": recipe.name, "impl": str(impl), "seeds": list(recipe.train_seeds),
                   "seconds": round(elapsed, 1), "jobs": jobs,
                   "experiments": {o.name: round(o.seconds, 1) for o in ordered},
                   "experiments_cpu": {o.name: round(o.cpu_seconds, 1) for o in ordered}, "heads": heads,
                   "claims": {c.id: {"goal": c.goal, "measured": c.measured, "holds": c.holds,
                                     "points_right": c.points_right, "word": holds_word(c, kind)} for c in claims}}
        Path(json_path).write_text(json.dumps(payload, indent=2, default=_json_default) + "\n")
    return claims


def _json_default(value: Any) -> Any:
    import numpy as np

    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


__all__ = ["Claim", "Context", "HEADS_COLUMNS", "Outcome", "shards", "holds_word", "plan_jobs", "run_job", "run_jobs",
           "fmt_rate", "fmt_worst", "head_row", "registry", "reproduce"]
