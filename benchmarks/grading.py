"""Grading throughput: notebooks of 01 graded per minute by ``course-il grade --jobs N`` on this machine.

A class of ``copies`` correct submissions (``solutions/01``) and ``copies``
untouched releases (``notebooks/01``, every exercise a stub) is graded by the
console script, as an instructor runs it (``--jobs 1`` and ``--jobs 2``, a
fresh grade book each time); the rate counts the whole command, start-up
included. Goal (issue 12): >= 30 notebooks per minute on 2 cores. ``CPU s``
counts the command and every process under it; ``per min, cores ours`` is
the rate those CPU seconds give when no one else uses the cores (on a shared
machine the wall-clock rate is lower; the load average says how shared).

Then where the seconds of one grading go: what a fresh interpreter importing
torch and the kit costs (the zygote pays it once per grading process instead
of once per exercise), the first optimizer step of a process (lazy imports
that every exercise child that trains pays, unless the zygote took a step
already), and each exercise's probes run in this process (notebook loaded,
probes called, no child) next to what the same exercise costs through the
sandbox. The load average is
printed beside each number: the machine may be shared.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TITLE = "grading throughput: notebook 01, course-il grade --jobs N (correct and stub submissions)"
GOAL_PER_MINUTE = 30.0
ROOT = Path(__file__).resolve().parents[1]
NB = "01_behavior_cloning.ipynb"
ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OMP_WAIT_POLICY": "PASSIVE", "MPLBACKEND": "Agg"}


def _load() -> str:
    return " ".join(f"{x:.1f}" for x in os.getloadavg())


def _row(what: str, jobs: int | None = None, notebooks: int | None = None, seconds: float | None = None,
         met: str | None = None, load: str | None = None, cpu: float | None = None) -> dict:
    per_min = None if notebooks is None or not seconds else round(60.0 * notebooks / seconds, 1)
    # what the same CPU seconds give when the cores are ours alone (the machine may be shared)
    idle = None if cpu is None or not notebooks else round(60.0 * notebooks * min(jobs or 1, os.cpu_count() or 1) / cpu, 1)
    return {"what": what, "jobs": jobs, "notebooks": notebooks, "seconds": None if seconds is None else round(seconds, 2),
            "per minute": per_min, "goal": GOAL_PER_MINUTE if met else None, "met": met,
            "CPU s": None if cpu is None else round(cpu, 1), "per min, cores ours": idle, "load 1/5/15 min": load}


def class_of(folder: Path, copies: int) -> Path:
    """``folder/s00 .. s{2*copies-1}/01_behavior_cloning.ipynb``: half solutions, half releases."""
    sources = [ROOT / "solutions" / NB] * copies + [ROOT / "notebooks" / NB] * copies
    for i, source in enumerate(sources):
        (folder / f"s{i:02d}").mkdir(parents=True, exist_ok=True)
        (folder / f"s{i:02d}" / NB).write_bytes(source.read_bytes())
    return folder


def time_batch(folder: Path, jobs: int) -> tuple[float, float]:
    """Wall and CPU seconds (the command and every process under it) of ``course-il grade 'folder/*/01_*.ipynb'
    --jobs N --csv``."""
    import resource

    book = folder.parent / f"grades-{jobs}.csv"
    book.unlink(missing_ok=True)
    cmd = [sys.executable, "-m", "autograder.cli", "grade", str(folder / "*" / "01_*.ipynb"), "--jobs", str(jobs),
           "--csv", str(book)]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env={**os.environ, **ENV}, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                          text=True, timeout=3600)
    seconds = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"course-il grade exited {proc.returncode}: {proc.stderr[-2000:]}")
    return seconds, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def child_start_up(repeats: int = 3) -> float:
    """Seconds of a fresh interpreter that imports what an exercise child imports (best of ``repeats``)."""
    code = ("import torch; torch.set_num_threads(1); import autograder.contract, autograder.core, "
            "autograder.checks_01, course_il.exercises")
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], env={**os.environ, **ENV}, check=True)
        best = min(best, time.perf_counter() - t0)
    return best


def first_optimizer_step() -> float:
    """Seconds of the first Adam step of a process that has imported torch (torch imports torch._dynamo and some
    800 modules then): what an exercise child that trains pays unless its zygote took that step already."""
    code = ("import time, torch; torch.set_num_threads(1); net = torch.nn.Linear(2, 1); t = time.perf_counter(); "
            "opt = torch.optim.Adam(net.parameters()); net(torch.zeros(1, 2)).sum().backward(); opt.step(); "
            "print(time.perf_counter() - t)")
    out = subprocess.run([sys.executable, "-c", code], env={**os.environ, **ENV}, check=True, capture_output=True,
                         text=True)
    return float(out.stdout.strip())


def probes_in_process(notebook: Path) -> dict[str, float]:
    """Seconds of each exercise's load + probes (every case), here, without a child."""
    import torch

    from autograder import contract
    from course_il.exercises import load, is_stub

    torch.set_num_threads(1)
    out = {}
    for ex in contract.exercises("01_behavior_cloning"):
        check = ex.get_check()
        t0 = time.perf_counter()
        fns = load(notebook, check.functions)
        funcs = [fns[name] for name in check.functions]
        if not any(is_stub(f) for f in funcs):
            for case in ex.cases:
                check.probe(*funcs, hidden=case == "hidden")
        out[ex.id] = time.perf_counter() - t0
    return out


def bench(seconds: float = 1.0, copies: int | None = None) -> list[dict]:
    """Rows: the rate at --jobs 1 and 2, then the breakdown of one grading of each kind."""
    from autograder.grading import grade_notebook

    copies = copies or (8 if seconds >= 1.0 else 2)
    rows = []
    with tempfile.TemporaryDirectory(prefix="course_il_bench_grading_") as tmp:
        folder = class_of(Path(tmp) / "submissions", copies)
        for jobs in (1, 2):
            load_before = _load()
            wall, cpu = time_batch(folder, jobs)
            rate = 60.0 * 2 * copies / wall
            rows.append(_row(f"{copies} solved + {copies} stubs", jobs, 2 * copies, wall,
                             "met" if rate >= GOAL_PER_MINUTE else "MISSED", f"{load_before} -> {_load()}", cpu))
    rows.append(_row("a fresh interpreter importing torch and the kit (what the zygote saves per exercise)",
                     seconds=child_start_up(), load=_load()))
    rows.append(_row("the first optimizer step of a process (lazy imports), in each training child",
                     seconds=first_optimizer_step(), load=_load()))
    for kind, path in (("solved", ROOT / "solutions" / NB), ("stub", ROOT / "notebooks" / NB)):
        here = probes_in_process(path)
        graded = grade_notebook(path)
        for r in graded.results:
            rows.append(_row(f"{kind} {r.exercise.id}: in its child / its probes here ({here[r.exercise.id]:.2f} s)",
                             seconds=r.seconds))
        rows.append(_row(f"{kind}: one whole grading_notebook", notebooks=1, seconds=graded.seconds, load=_load()))
    return rows


if __name__ == "__main__":
    import argparse

    from course_il.evaluate import format_table

    parser = argparse.ArgumentParser(description=TITLE)
    parser.add_argument("--copies", type=int, default=8, help="submissions of each kind (default 8)")
    args = parser.parse_args()
    os.environ.update(ENV)
    print(TITLE)
    print(format_table(bench(copies=args.copies)))
