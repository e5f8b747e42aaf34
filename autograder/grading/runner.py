"""Grade notebooks: which assignment a file is, each exercise in its sandbox, the verdicts.

``grade_notebook(path)`` runs every exercise of the notebook's contract
(``autograder.contract``) in its own child process (``sandbox.run_probes``),
judges the returned data here, in the parent, against the reference data of
``autograder/expected``, and returns a ``NotebookResult``. An exercise is
all-or-nothing, like the nbgrader test cell with the same points.

Who is at fault decides the outcome: an ``AssertionError`` from a judge is the
student's answer (``failed``); any other exception from a judge is a bug in the
grader (``grader error``, and ``course-il grade`` exits non-zero); expected data
that lack a case or part the judge needs are a stale ``autograder/expected``
file (``StaleExpectedError``, raised before any judging).
"""

from __future__ import annotations

import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

from autograder import contract
from autograder.core import ExpectedDataError, expected_for, validate_expected
from course_il.exercises import ExerciseLoadError, exercise_cells, read_notebook
from autograder.grading.sandbox import DEFAULT_MEMORY_MB, DEFAULT_TIMEOUT, ProbeRun, run_probes


GRADER_ERROR = "grader error"  # the status of an exercise whose judge crashed: a bug in the grader


class GradingError(Exception):
    """A file cannot be graded (no such file, not a notebook, unknown assignment)."""


class StaleExpectedError(GradingError):
    """The grader's own expected data do not fit its checks: nothing can be graded until
    ``course-il assign`` regenerates ``autograder/expected``."""


@dataclass
class ExerciseResult:
    """The verdict on one exercise.

    ``status`` is ``passed``, ``failed`` (a check's assertion), ``error`` (the
    student's code raised, the notebook does not load, or a function is still
    the release's stub: summary ``not done: ...``), ``timeout``,
    ``crashed`` or ``grader error`` (a bug in the grader); ``summary`` is the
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


def _verdict(ex: contract.Exercise, run: ProbeRun, timeout: float, memory_mb: int | None) -> ExerciseResult:
    points = float(ex.points)

    def result(status: str, summary: str, message: str = "") -> ExerciseResult:
        return ExerciseResult(ex, points if status == "passed" else 0.0, status, summary, message, run.seconds)

    if run.status == "load_error":
        msg = run.load_error["message"]
        return result("error", f"error: {_first_line(msg)}", msg)
    if run.status == "timeout":
        done = ", ".join(run.cases) or "none"
        return result("timeout", f"timeout after {timeout:g}s",
                      f"the exercise did not finish within {timeout:g} s (cases finished: {done}). "
                      "Look for a loop that never ends or far more work than the exercise asks for.")
    check = ex.get_check()
    for case in ex.cases:
        rec = run.cases.get(case)
        if rec is None:
            out = (run.stderr_tail or run.stdout_tail).strip()
            return result("crashed", f"crashed ({run.crash_description()})",
                          f"the grading process ended ({run.crash_description()}) before the {case} checks finished: "
                          "does your code call os._exit, crash the interpreter, or run out of memory?"
                          + (f"\nlast output:\n{out[-1500:]}" if out else ""))
        if rec["status"] == "error" and rec.get("exception") == "ExerciseNotDone":
            return result("error", f"not done: {rec['message']}", rec["message"])
        if rec["status"] == "error":
            where = f" at {rec['student_line']}" if rec.get("student_line") else ""
            exc = f"{rec['exception']}: {rec['message']}" if rec["message"] else rec["exception"]
            if rec.get("memory") and memory_mb:
                exc += f" (the memory limit is {memory_mb} MB)"
            short = _first_line(exc)
            short = short if len(short) <= 70 else short[:67] + "..."
            cell = f" in {rec['student_cell']}" if rec.get("student_cell") else ""
            hint = f"\nhint: {rec['hint']}" if rec.get("hint") else ""
            return result("error", f"error: {short}{where}",
                          f"{case} checks: your code raised {exc}{cell}{hint}\n{rec.get('traceback', '').rstrip()}")
        try:
            expected = expected_for(ex.notebook, check.name, case) if check.uses_expected else None
            validate_expected(check, ex.notebook, case, rec["data"], expected)
        except ExpectedDataError as exc:
            raise StaleExpectedError(str(exc)) from None
        try:
            check.judge(rec["data"], expected, case == "hidden")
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
    exercises of ``notebook`` need (checked before any student code runs)."""
    for ex in contract.exercises(notebook):
        check = ex.get_check()
        if not check.uses_expected:
            continue
        for case in check.cases:
            try:
                expected_for(notebook, check.name, case)
            except ExpectedDataError as exc:
                raise StaleExpectedError(str(exc)) from None


def grade_notebook(
    path: str | Path,
    timeout: float = DEFAULT_TIMEOUT,
    memory_mb: int | None = DEFAULT_MEMORY_MB,
    exercise_ids: list[str] | None = None,
) -> NotebookResult:
    """Grade every exercise of one notebook file, each in its own sandboxed process.

    ``exercise_ids`` restricts grading to some exercises (e.g. ``["01.fit"]``);
    ``memory_mb`` None (or 0) means no memory limit. Raises ``GradingError`` when
    the file cannot be graded at all, ``StaleExpectedError`` (a subclass) when
    the grader's expected data are out of date.
    """
    path = Path(path)
    notebook = identify(path)
    check_expected(notebook)
    out = NotebookResult(path, notebook)
    t0 = time.perf_counter()
    for ex in contract.exercises(notebook):
        if exercise_ids is not None and ex.id not in exercise_ids:
            continue
        run = run_probes(path, ex.id, ex.cases, timeout=timeout, memory_mb=memory_mb or None)
        out.results.append(_verdict(ex, run, timeout, memory_mb))
        failed = {r.message for r in out.results}
        out.skipped += [m for m in run.skipped if m not in out.skipped and m not in failed]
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
