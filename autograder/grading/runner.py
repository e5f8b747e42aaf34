"""Grade notebooks: which assignment a file is, each exercise in its sandbox, the verdicts.

``grade_notebook(path)`` runs every exercise of the notebook's contract
(``autograder.contract``) in its own child process (``sandbox.run_isolated``),
judges the returned data here, in the parent, and returns a ``NotebookResult``.
An exercise is all-or-nothing, like the nbgrader test cell with the same points.

Two paths, two guarantees:

* **self-grading** (the default): the judges compare with the expected data
  shipped in ``autograder/expected``. A submission can read or replay those, so
  this path grades honest work and contains mistakes; it is no defence against
  a student who sets out to cheat.
* **instructor** (``reference=solutions/``): the probes' inputs are drawn
  from a salt the submission cannot know before it runs (``probe_seed``), the
  judges compare with reference outputs computed for that salt from the
  solution notebooks in a process that runs no student code
  (``autograder.grading.reference``), and the student's children run isolated
  (an unprivileged uid in an empty folder that cannot read the solutions, the
  reference outputs or the stored expected data); a machine that cannot
  isolate (not root, not Linux) stops the grading before anything runs.
  Replayed or forged data then fail the judges that compare with the reference
  outputs (what stays outside: ``autograder.grading.reference``). ``NotebookResult.salt`` records
  the salt, so a regrade with the same salt reproduces every verdict.

Who is at fault decides the outcome: an ``AssertionError`` from a judge is the
student's answer (``failed``); data from a child that do not fit the probe's
schema (keys or kinds the probe never writes) are that exercise's failure
(``rejected``); any other exception from a judge is a bug in the grader
(``grader error``, and ``course-il grade`` exits non-zero); expected data that
lack a check or case are a stale ``autograder/expected`` file
(``StaleExpectedError``, raised before any student code runs), and reference
outputs that cannot be computed stop the grading as well (``ReferenceFailed``).
"""

from __future__ import annotations

import os
import secrets
import time
import traceback
from dataclasses import dataclass, field
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import autograder.core
from autograder import contract
from autograder.core import ExpectedDataError, expected_for, salted, schema_problem
from course_il.exercises import ExerciseLoadError, exercise_cells, read_notebook
from autograder.grading.options import Timeouts
from autograder.grading import sandbox
from autograder.grading.sandbox import ProbeRun, ProbeSpec, run_isolated
from autograder.limits import DEFAULT_MEMORY_MB, GradingError


GRADER_ERROR = "grader error"  # the status of an exercise whose judge crashed: a bug in the grader
REJECTED = "rejected"  # the status of an exercise whose child returned data that are not the probe's


def timeout_for(ex: contract.Exercise, timeout: Timeouts = None) -> float:
    """The wall-clock seconds that apply to ``ex``: its own timeout unless ``timeout`` overrides it."""
    if timeout is None:
        return float(ex.timeout)
    if isinstance(timeout, Mapping):
        return float(timeout.get(ex.id, ex.timeout))
    return float(timeout)


def check_timeouts(timeout: Timeouts) -> None:
    """``ValueError`` unless ``timeout`` is a valid ``grade_notebook`` timeout (seconds > 0, known ids)."""
    if timeout is None:
        return
    if isinstance(timeout, Mapping):
        known = {ex.id for ex in contract.exercises()}
        unknown = sorted(set(timeout) - known)
        if unknown:
            raise ValueError(f"a timeout for unknown exercise(s) {', '.join(unknown)}; see course-il grade --list")
        values = list(timeout.values())
    else:
        values = [timeout]
    for value in values:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
            raise ValueError(f"a timeout must be > 0 seconds, got {value!r}")


class StaleExpectedError(GradingError):
    """The grader's own expected data do not fit its checks: nothing can be graded until
    ``course-il assign`` regenerates ``autograder/expected``."""


class ReferenceFailed(StaleExpectedError):
    """The instructor's path cannot run: the reference outputs cannot be computed from the solutions
    folder (a notebook missing from it, a solution that fails its own probes), or the sandbox cannot
    isolate the student's code here (not root, not Linux). The same for every file: nothing is graded."""


def draw_salt() -> int:
    """A fresh probe salt in [1, 2**31 - 1] from the OS's randomness (``secrets``): no submission can
    know it before its grading starts."""
    return secrets.randbelow(2**31 - 1) + 1


@dataclass
class ExerciseResult:
    """The verdict on one exercise.

    ``status`` is ``passed``, ``failed`` (a check's assertion), ``error`` (the
    student's code raised, the notebook does not load, or a function is still
    the release's stub: summary ``not done: ...``), ``timeout``,
    ``crashed``, ``rejected`` (the child's data are not what the probe writes:
    forged or mangled results) or ``grader error`` (a bug in the grader); ``summary`` is the
    one-line status the table shows (``failed: <first line>``), ``message`` the
    full feedback.
    """

    exercise: contract.Exercise
    score: float
    status: str
    summary: str
    message: str = ""
    seconds: float = 0.0

    @property
    def max_score(self) -> float:
        return float(self.exercise.points)



@dataclass
class NotebookResult:
    """All exercise verdicts of one notebook file.

    ``notebook`` is the assignment (contract notebook stem), or ``""`` when a file
    that could not be graded does not say which. ``error`` is set when the file
    could not be graded at all (missing, not a notebook, not an assignment): then
    every exercise of a known assignment scores 0 with that message.
    """

    path: Path
    notebook: str
    results: list[ExerciseResult] = field(default_factory=list)
    seconds: float = 0.0
    error: str | None = None
    skipped: list[str] = field(default_factory=list)
    """load errors of cells that were skipped (each costs only the exercises it defines)"""
    salt: int | None = None
    """the probe salt of the instructor's path (``--reference``; regrade with ``--salt``); None when self-graded"""
    reference: Path | None = None
    """the solutions folder the reference outputs came from (instructor's path), else None"""
    isolated: bool = False
    """whether the student's children ran isolated (unprivileged, without access to the reference)"""

    @property
    def grader_errors(self) -> list[ExerciseResult]:
        """The exercises whose judge crashed (a bug in the grader, not a verdict)."""
        return [r for r in self.results if r.status == GRADER_ERROR]

    @property
    def score(self) -> float:
        return float(sum(r.score for r in self.results))

    @property
    def max_score(self) -> float:
        return float(sum(r.max_score for r in self.results))


def identify(path: str | Path) -> str:
    """The contract notebook (assignment) a file is: by its name, else by its nbgrader test cells.

    Raises ``GradingError`` when the file is missing, is not a notebook or matches no assignment.
    """
    path = Path(path)
    try:
        nb = read_notebook(path)
    except ExerciseLoadError as exc:
        raise GradingError(str(exc)) from None
    if path.stem in contract.NOTEBOOKS:
        return path.stem
    # a renamed copy ("01_behavior_cloning (1).ipynb", "alice.ipynb") still has its test cells
    grade_ids = {c.grade_id for c in exercise_cells(nb) if c.kind == "test"}
    for stem, group in contract.NOTEBOOKS.items():
        if {ex.grade_id for ex in group} <= grade_ids:
            return stem
    raise GradingError(
        f"cannot tell which assignment {path} is: its name is not one of {', '.join(n + '.ipynb' for n in contract.NOTEBOOKS)} "
        "and it has none of their nbgrader test cells. Grade the notebook file of the release "
        "(e.g. notebooks/01_behavior_cloning.ipynb)."
    )


def _first_line(text: str) -> str:
    return next((line.strip() for line in text.splitlines() if line.strip()), "")


def _text(value: Any) -> str:
    """A field of a child's record as text (a forged record may hold anything)."""
    return value if isinstance(value, str) else "" if value is None else str(value)


def _record_problem(rec: Any) -> str | None:
    """Why a child's record of one case is not one the child writes (``autograder.grading.child``), or None."""
    if not isinstance(rec, dict):
        return "a case record that is not an object"
    if rec.get("status") == "ok":
        return None if "data" in rec else "an 'ok' record without data"
    if rec.get("status") == "error":
        return None if isinstance(rec.get("exception"), str) else "an error record without its exception"
    return f"a case record with status {_text(rec.get('status'))[:40]!r}"


def _verdict(ex: contract.Exercise, run: ProbeRun, timeout: float, memory_mb: int | None,
             reference: dict[str, Any] | None = None, salt: int = 0) -> ExerciseResult:
    """The verdict on one exercise from its child's ``run``.

    ``reference`` (the instructor's path) maps each case to the reference outputs of the exercise's check
    for ``salt``; without it the stored expected data are the reference, and ``salt`` is 0.
    """
    points = float(ex.points)

    def result(status: str, summary: str, message: str = "") -> ExerciseResult:
        note = run.leftover_note()  # processes the student's code left running (killed): said, whatever the verdict
        message = f"{message}\n{note}" if note and message else (note or message)
        return ExerciseResult(ex, points if status == "passed" else 0.0, status, summary, message, run.seconds)

    def rejected(case: str | None, problem: str) -> ExerciseResult:
        where = f"{case} checks: " if case else ""
        stale = ("" if reference is not None else
                 "\n(If every submission is rejected so, the grader's autograder/expected may be stale instead: "
                 "run `course-il assign`.)")
        return result(REJECTED, f"{REJECTED}: {problem}",
                      f"{where}what the grading process returned for this exercise is not what its probe writes "
                      f"({problem}). That happens when code changes how the grader runs or records the checks "
                      "(patching json, the checks or the results file); the exercise scores 0." + stale)

    if run.status == REJECTED:
        return rejected(None, _text(run.rejected) or "malformed results")
    if run.status == "load_error":
        msg = _text(run.load_error.get("message") if isinstance(run.load_error, dict) else run.load_error)
        return result("error", f"error: {_first_line(msg)}", msg)
    if run.status == "timeout":
        done = ", ".join(run.cases) if isinstance(run.cases, dict) and run.cases else "none"
        return result("timeout", f"timeout after {timeout:g}s",
                      f"the exercise did not finish within {timeout:g} s (cases finished: {done}). "
                      "Look for a loop that never ends or far more work than the exercise asks for.")
    check = ex.get_check()
    cases = run.cases if isinstance(run.cases, dict) else {}
    for case in ex.cases:
        rec = cases.get(case)
        if rec is None:
            out = (run.stderr_tail or run.stdout_tail).strip()
            return result("crashed", f"crashed ({run.crash_description()})",
                          f"the grading process ended ({run.crash_description()}) before the {case} checks finished: "
                          "does your code call os._exit, crash the interpreter, or run out of memory?"
                          + (f"\nlast output:\n{out[-1500:]}" if out else ""))
        problem = _record_problem(rec)
        if problem is not None:
            return rejected(case, problem)
        if rec["status"] == "error" and rec.get("exception") == "ExerciseNotDone":
            return result("error", f"not done: {_text(rec.get('message'))}", _text(rec.get("message")))
        if rec["status"] == "error":
            where = f" at {_text(rec['student_line'])}" if rec.get("student_line") else ""
            message = _text(rec.get("message"))
            exc = f"{rec['exception']}: {message}" if message else rec["exception"]
            if rec.get("memory") and memory_mb:
                exc += f" (the memory limit is {memory_mb} MB)"
            short = _first_line(exc)
            short = short if len(short) <= 70 else short[:67] + "..."
            cell = f" in {_text(rec['student_cell'])}" if rec.get("student_cell") else ""
            hint = f"\nhint: {_text(rec['hint'])}" if rec.get("hint") else ""
            return result("error", f"error: {short}{where}",
                          f"{case} checks: your code raised {exc}{cell}{hint}\n{_text(rec.get('traceback')).rstrip()}")
        data = rec["data"]
        if reference is not None:
            schema = reference[case]
            expected = schema if check.uses_expected else None
        else:
            try:
                expected = expected_for(ex.notebook, check.name, case) if check.uses_expected else None
            except ExpectedDataError as exc:  # check_expected ran first: only a file changed meanwhile gets here
                raise StaleExpectedError(str(exc)) from None
            schema = expected
        problem = schema_problem(data, schema)
        if problem is not None:
            return rejected(case, problem)
        try:
            with salted(salt):  # judges that rebuild a case from its seed must see the child's salt
                check.judge(data, expected, case == "hidden")
        except AssertionError as exc:
            text = str(exc)
            return result("failed", f"failed: {_first_line(text)}", f"{case} checks: {text}")
        except Exception as exc:  # the probe data are the probe's own: a judge that cannot read them is a bug
            return result(GRADER_ERROR, f"{GRADER_ERROR}: {type(exc).__name__} in the judge of {check.name}",
                          f"{case} checks: the grader failed while judging this exercise ({type(exc).__name__}: {exc}). "
                          "This is a bug in the grader, not a verdict on your code: tell your instructor.\n"
                          + "".join(traceback.format_exception(exc)).rstrip())
    return result("passed", "passed")


def check_expected(notebook: str) -> None:
    """Raise ``StaleExpectedError`` unless ``autograder/expected`` holds every check and case the
    exercises of ``notebook`` need, each a JSON object (checked before any student code runs)."""
    for ex in contract.exercises(notebook):
        check = ex.get_check()
        if not check.uses_expected:
            continue
        for case in check.cases:
            try:
                data = expected_for(notebook, check.name, case)
            except ExpectedDataError as exc:
                raise StaleExpectedError(str(exc)) from None
            if not isinstance(data, dict):
                raise StaleExpectedError(f"{autograder.core.expected_path(notebook)}: the expected data of check "
                                         f"{check.name!r}, case {case!r} are not a JSON object: run `course-il assign`")


def hidden_paths(reference: str | Path) -> tuple[Path, ...]:
    """What the student's children must not read in the instructor's path: the solutions folder given,
    the reference outputs, the stored expected data, and a solutions/ folder next to the installed kit."""
    from autograder.grading.reference import reference_dir

    paths = [Path(reference).resolve(), reference_dir(), Path(autograder.core.EXPECTED_DIR).resolve()]
    beside = Path(autograder.core.__file__).resolve().parents[1] / "solutions"
    if beside.is_dir():
        paths.append(beside)
    return tuple(dict.fromkeys(paths))


def isolation_options(reference: str | Path) -> dict[str, Any]:
    """The ``ProbeSpec`` fields of the instructor's path for this reference folder (``isolate``, ``hide``),
    or ``ReferenceFailed`` when this machine cannot isolate (checked before anything runs)."""
    problem = sandbox.isolation_problem()
    if problem:
        raise ReferenceFailed(f"the instructor's path (--reference) runs the student's code as an unprivileged "
                              f"user, which {problem}: run it as root on Linux or in a container where you are root "
                              "(Gradescope's autograder, a JupyterHub grader pod, Docker)")
    return {"isolate": True, "hide": hidden_paths(reference)}


def grade_notebook(
    path: str | Path,
    timeout: Timeouts = None,
    memory_mb: int | None = DEFAULT_MEMORY_MB,
    exercise_ids: list[str] | None = None,
    *,
    reference: str | Path | None = None,
    salt: int | None = None,
) -> NotebookResult:
    """Grade every exercise of one notebook file, each in its own sandboxed process.

    ``timeout`` None gives each exercise its own wall-clock limit (``Exercise.timeout``,
    ``course-il grade --list``); seconds override it for every exercise, a mapping
    ``{exercise id: seconds}`` for those it names (``timeout_for``).
    ``exercise_ids`` restricts grading to some exercises (e.g. ``["01.fit"]``);
    ``memory_mb`` None (or 0) means no memory limit. ``reference`` (a solutions
    folder) takes the instructor's path: probes salted with ``salt`` (default: a
    fresh ``draw_salt()``), reference outputs computed from the solutions, the
    children isolated; ``salt`` without ``reference`` is refused (the stored
    expected data are those of salt 0). Raises ``GradingError`` when the file
    cannot be graded at all, ``StaleExpectedError`` (a subclass) when the
    grader's expected data are out of date, ``ReferenceFailed`` (a subclass of
    that) when the reference outputs cannot be computed.
    """
    path = Path(path)
    check_timeouts(timeout)
    if reference is None and salt not in (None, 0):
        raise ValueError("a probe salt needs the reference path (reference=solutions/): the stored expected data "
                         "are those of salt 0")
    if reference is not None and salt is not None and (isinstance(salt, bool) or not isinstance(salt, int) or salt < 1):
        raise ValueError(f"the probe salt of the reference path must be an integer >= 1, got {salt!r} (salt 0 is the "
                         "stored cases, which a submission can know)")
    notebook = identify(path)
    selected = [ex for ex in contract.exercises(notebook) if exercise_ids is None or ex.id in exercise_ids]
    refs: dict[str, dict[str, Any]] | None = None
    extra: dict[str, Any] = {}
    if reference is None:
        check_expected(notebook)
        used_salt = 0
    else:
        from autograder.grading.reference import ReferenceUnavailable, reference_outputs

        used_salt = draw_salt() if salt is None else salt
        extra = {"salt": used_salt, **isolation_options(reference)}
        try:  # before any student code of this notebook runs
            refs = reference_outputs(reference, notebook, used_salt, {ex.check for ex in selected})
        except ReferenceUnavailable as exc:
            raise ReferenceFailed(str(exc)) from None
    out = NotebookResult(path, notebook, salt=used_salt if reference is not None else None,
                         reference=Path(reference) if reference is not None else None,
                         isolated=bool(extra.get("isolate")))
    t0 = time.perf_counter()
    # the stand-ins come from the reference too (autograder.core.reference_stand_ins): the grader's zygote, started
    # with the first child, inherits the variable; the caller's environment is left as it was
    unset = reference is not None and autograder.core.SOLUTIONS_ENV not in os.environ
    if unset:
        os.environ[autograder.core.SOLUTIONS_ENV] = str(Path(reference).resolve())
    try:
        for ex in selected:
            seconds = timeout_for(ex, timeout)
            run = run_isolated(ProbeSpec(path, ex.id, ex.cases, timeout=seconds, memory_mb=memory_mb or None, **extra))
            out.results.append(_verdict(ex, run, seconds, memory_mb, refs[ex.check] if refs is not None else None,
                                        used_salt))
            failed = {r.message for r in out.results}
            out.skipped += [m for m in run.skipped if isinstance(m, str) and m not in out.skipped and m not in failed]
    finally:
        if unset:
            os.environ.pop(autograder.core.SOLUTIONS_ENV, None)
    out.seconds = time.perf_counter() - t0
    return out


def ungradable(path: str | Path, error: str, exercise_ids: list[str] | None = None) -> NotebookResult:
    """The 0-point result of a file that could not be graded, with ``error`` as its message.

    When the file's name says which assignment it is (``01_behavior_cloning.ipynb``),
    each of its exercises scores 0 of its points, so a total out of the full
    points is still reported; otherwise there are no exercises.
    """
    path = Path(path)
    notebook = path.stem if path.stem in contract.NOTEBOOKS else ""
    results = [
        ExerciseResult(ex, 0.0, "error", f"error: the notebook could not be graded: {_first_line(error)}", error)
        for ex in (contract.exercises(notebook) if notebook else [])
        if exercise_ids is None or ex.id in exercise_ids
    ]
    return NotebookResult(path, notebook, results, error=error)
