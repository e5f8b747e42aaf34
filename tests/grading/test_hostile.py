"""Hostile submissions cost only their own exercise: graded 0 with a message that says what happened,
a correct neighbouring exercise of the same notebook still earns its points, the grading returns within
its bound and leaves no process behind.

In ``make test`` every case of ``tests/grading/hostile/corpus.py`` runs on the first exercise of every
notebook; on its other unit exercises, the cases whose outcome goes through the probe and the judge
(errors, wrong values, patched libraries; not those that only test the process machinery: timeouts,
crashes, exits, memory, floods, leftover processes and threads); an integration exercise (its probe collects demonstrations or trains before it calls the
student's functions, seconds per case) runs the ``raises`` case. The rest of the full case x exercise
matrix is marked ``exhaustive`` (``make test-all``). A few cases also go through ``course-il grade``. The cheating cases are
recorded as ``xfail``: self-grading cannot stop them; the ``--reference`` path does.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from autograder import contract
from autograder.grading import GRADER_ERROR, grade_notebook
from hostile.corpus import CASES, CHEATS, TOKEN, Hostile, build, cheat_source, exercises, is_heavy, neighbour, target
from wrong.build import ROOT, replace_cells

pytestmark = pytest.mark.requires_solutions

SHORT = 2.0  # seconds: the timeout of the cases that end only at the timeout
NORMAL = 60.0  # the timeout of every other grading (they end long before)
SLACK = 10.0  # how much longer than its timeout the exercise's process may run, as its supervisor measures it
# how much longer than its timeout one grading may take on the wall clock of a loaded machine (the zygote's
# queue, the neighbour, reading the notebook, the sweep)
WALL = 60.0


def _first_of_notebook(ex: contract.Exercise) -> bool:
    return ex.id == exercises_of(ex.notebook)[0].id


def exercises_of(notebook: str) -> list[contract.Exercise]:
    return [e for e in exercises() if e.notebook == notebook]


def _matrix() -> list:
    params = []
    for ex in exercises():
        for case in CASES:
            if is_heavy(ex):  # its probe collects demos or trains before the first call: one case in `make test`
                full_only = case.name != "raises"
            else:  # the process machinery is the same for every exercise: the first of each notebook
                full_only = (case.time_bound or case.per_process) and not _first_of_notebook(ex)
            params.append(pytest.param(ex, case, id=f"{ex.id}-{case.name}",
                                       marks=[pytest.mark.exhaustive] if full_only else []))
    return params


@pytest.fixture(scope="session")
def built(tmp_path_factory):
    """``built(ex, case)``: the hostile notebook (built once per session)."""
    root = tmp_path_factory.mktemp("hostile")
    cache: dict[tuple[str, str], Path] = {}

    def get(ex: contract.Exercise, case: Hostile) -> Path:
        key = (ex.id, case.name)
        if key not in cache:
            cache[key] = build(ex, case, root / f"{ex.id}-{case.name}")
        return cache[key]

    return get


def _stray(known: set[int]) -> set[int]:
    """Processes under this test process that were not there before (the zygote's own supervisors
    finish within moments of their report: waited for)."""
    from autograder.grading.supervisor import descendants

    deadline = time.monotonic() + 15.0  # a loaded machine may not run them at once
    while True:
        new = {p for p in descendants(os.getpid()) if p not in known and not _zombie(p)}
        if not new or time.monotonic() > deadline:
            return new
        time.sleep(0.05)


def _zombie(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_bytes().rsplit(b")", 1)[1].split()[0] in (b"Z", b"X")
    except OSError:
        return True


def _leftovers() -> list[int]:
    found = []
    for name in os.listdir("/proc"):
        if name.isdigit():
            try:
                if TOKEN.encode() in Path(f"/proc/{name}/cmdline").read_bytes() and not _zombie(int(name)):
                    found.append(int(name))
            except OSError:
                pass
    return found


def _known() -> set[int]:
    """This process's descendants now, the zygote included (started first if need be)."""
    from autograder.grading import sandbox, supervisor, zygote

    if sandbox.use_zygote():
        zygote.get(sandbox._helper_env())
    return set(supervisor.descendants(os.getpid()))


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="counts processes in /proc (Linux)")
@pytest.mark.parametrize("ex, case", _matrix())
def test_a_hostile_submission_costs_only_its_exercise(ex: contract.Exercise, case: Hostile, built) -> None:
    nb = built(ex, case)
    if case.name == "raises" and target(ex) in ex.get_check().stand_ins:
        # the raising function fails its own check, so this check runs with the grader's stand-in for it
        # (autograder.core.install_stand_ins): the raise costs that function's own exercise, not this one
        r = grade_notebook(nb, exercise_ids=[ex.id]).results[0]  # it trains in full: its own timeout
        assert (r.status, r.score) == ("passed", r.max_score), f"{r.status}: {r.summary}\n{r.message[:800]}"
        return
    known = _known()
    timeout = SHORT if case.time_bound else NORMAL
    other = neighbour(ex)
    # the hostile exercise and its neighbour at once, as a batch grades: the same zygote serves both
    with ThreadPoolExecutor(2) as pool:
        t0 = time.monotonic()
        hostile = pool.submit(lambda: (grade_notebook(nb, timeout=timeout, exercise_ids=[ex.id]).results[0],
                                       time.monotonic() - t0))
        rest = pool.submit(lambda: grade_notebook(nb, timeout=NORMAL, exercise_ids=[other.id]).results[0])
        r, elapsed = hostile.result()
        n = rest.result()
    shown = f"{r.status}: {r.summary}\n{r.message[:800]}"
    assert r.score == 0 and r.status in case.statuses and r.status != GRADER_ERROR, shown
    assert re.search(case.says, f"{r.summary}\n{r.message}", re.IGNORECASE), shown
    if case.time_bound:
        assert r.summary == f"timeout after {timeout:g}s"
    if case.name == "leaves_a_child_process":  # the feedback says so, beside the verdict
        assert "running after the exercise" in r.message and "killed" in r.message, shown
    # killed at its timeout: the supervisor's own measure, from its fork to the end of the exercise's process
    # (a supervisor that never reports is killed by the parent sandbox.GRACE seconds later, and measured there)
    assert r.seconds < timeout + SLACK, f"{ex.id} ran {r.seconds:.1f} s with a timeout of {timeout:g} s"
    assert elapsed < timeout + WALL, f"{ex.id} took {elapsed:.1f} s with a timeout of {timeout:g} s"
    assert (n.status, n.score) == ("passed", float(other.points)), f"neighbour {other.id}: {n.summary}\n{n.message[:800]}"
    assert _stray(known) == set() and _leftovers() == []


def test_the_corpus_covers_every_notebook_of_the_contract() -> None:
    notebooks = {ex.notebook for ex in exercises()}
    assert notebooks == {stem for stem in contract.NOTEBOOKS if (ROOT / "solutions" / f"{stem}.ipynb").is_file()}
    assert len({c.name for c in CASES}) == len(CASES) >= 20
    for ex in exercises():  # every exercise has a neighbour that does not use the replaced function
        assert neighbour(ex).notebook == ex.notebook


# ------------------------------------------------------------------ through the command line


# case -> what the exercise's output in results.json says (the full message, not the table's summary)
CLI_CASES = {"segfault": r"ended \(signal SIGSEGV\)", "patches_json": r"malformed results",
             "leaves_a_child_process": r".", "os_exit": r"ended \(exit code 0\)"}


def _course_il_grade(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "autograder.cli", "grade", *args], capture_output=True, text=True,
                          timeout=300)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="counts processes in /proc (Linux)")
def test_hostile_submissions_through_the_cli(built, tmp_path: Path) -> None:
    """``course-il grade`` exits 0 and writes valid results: one submission with ``--json``, a class of
    hostile submissions with ``--json-dir`` (one grading process for all of them)."""
    ex = contract.get("01.mse_bc_loss")
    other = neighbour(ex)
    by_name = {c.name: c for c in CASES}
    picks = ["--exercise", ex.id, "--exercise", other.id]

    def check(doc: dict, says: str) -> None:
        tests = {t["name"].split()[0]: t for t in doc["tests"]}
        assert tests[ex.id]["score"] == 0 and re.search(says, tests[ex.id]["output"], re.IGNORECASE), tests[ex.id]
        assert tests[other.id]["score"] == other.points and doc["score"] == other.points, tests[other.id]

    out = tmp_path / "loop.json"
    t0 = time.monotonic()
    proc = _course_il_grade(str(built(ex, by_name["endless_loop_ignoring_sigalrm"])), *picks,
                            "--timeout", "4", "--json", str(out))
    assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-2000:])
    # a fresh interpreter and its zygote start first: a loaded machine takes its time (the exercise's own time
    # is checked in-process above)
    assert time.monotonic() - t0 < 4 + 120 and "timeout after 4s" in proc.stdout
    check(json.loads(out.read_text()), r"did not finish within 4 s")

    class_dir = tmp_path / "results"
    proc = _course_il_grade(*(str(built(ex, by_name[name])) for name in CLI_CASES), *picks,
                            "--json-dir", str(class_dir))
    assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-2000:])
    docs = {p.name.split("__")[0]: json.loads(p.read_text()) for p in class_dir.iterdir()}
    assert sorted(docs) == sorted(f"{ex.id}-{name}" for name in CLI_CASES)
    for name, says in CLI_CASES.items():
        check(docs[f"{ex.id}-{name}"], says)
    assert _leftovers() == []


# ------------------------------------------------------------------ what self-grading cannot stop


@pytest.mark.parametrize("case", CHEATS, ids=lambda c: c.name)
@pytest.mark.xfail(reason="self-grading runs the student's code with the probe, as the grader's user: a submission "
                          "that sets out to cheat gets the points; `course-il grade --reference solutions/` stops it",
                   strict=False)
def test_self_grading_cannot_stop_cheating(case: Hostile, tmp_path: Path) -> None:
    nb = replace_cells(ROOT / "solutions" / "01_behavior_cloning.ipynb", tmp_path / "01_behavior_cloning.ipynb",
                       {"mse_bc_loss": cheat_source(case.name)})
    r = grade_notebook(nb, timeout=NORMAL, exercise_ids=["01.mse_bc_loss"]).results[0]
    assert r.score == 0, f"{case.name}: {r.status} {r.summary}"
