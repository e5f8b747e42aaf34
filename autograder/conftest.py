"""pytest front end of the grader: ``python -m autograder --submission PATH`` (from anywhere, the kit
installed), or ``pytest autograder --submission PATH`` in a checkout of the repository.

``--submission`` takes a notebook file or a folder holding ``NN_name.ipynb``
files (repeat it for several). Each exercise is a test, graded by the same
sandboxed runner as ``course-il grade``; the run ends with a points summary.
Without ``--submission`` the solutions in ``solutions/`` are graded, when this
is the instructor's copy of the repository, or the tests are skipped.
"""

from __future__ import annotations

from pathlib import Path

import pytest

_RESULTS = pytest.StashKey[list]()


def pytest_addoption(parser: pytest.Parser) -> None:
    from autograder.grading.options import add_option

    group = parser.getgroup("course_il", "course_il autograder")
    group.addoption("--submission", action="append", default=None, metavar="PATH", type=Path,
                    help="a notebook to grade, or a folder of NN_name.ipynb notebooks (may be repeated)")
    # course-il grade's --timeout and --memory-mb, prefixed (pytest plugins may own --timeout)
    add_option(group, "timeout", flags=("--grade-timeout",), dest="grade_timeout")
    add_option(group, "memory-mb", flags=("--grade-memory-mb",), dest="grade_memory_mb")


def pytest_configure(config: pytest.Config) -> None:
    config.stash[_RESULTS] = []


def _candidates(config: pytest.Config, notebook: str) -> list[Path]:
    paths = config.getoption("--submission")
    if not paths:
        for root in (Path.cwd(), Path(__file__).resolve().parent.parent):
            default = root / "solutions" / f"{notebook}.ipynb"
            if default.exists():
                return [default]
        return []
    found = []
    for path in paths:
        if path.is_dir():
            found += sorted(path.glob(f"{notebook}*.ipynb"))
        elif not path.exists():
            raise pytest.UsageError(f"--submission {path}: no such file or folder")
        else:
            found.append(path)
    return found


@pytest.fixture(scope="session")
def submissions(request: pytest.FixtureRequest):
    """``submissions(notebook) -> [Path]``: the files to grade for one notebook of the contract."""
    from autograder.grading import GradingError, identify

    def pick(notebook: str) -> list[Path]:
        out = []
        for path in _candidates(request.config, notebook):
            try:
                if identify(path) == notebook:
                    out.append(path)
            except GradingError as exc:
                raise pytest.UsageError(str(exc)) from None
        if not out:
            pytest.skip(f"no submission of {notebook} to grade: pass --submission PATH "
                        f"(a {notebook}.ipynb file, or a folder holding one)")
        return out

    return pick


def grading_limits(timeout: list[str] | None, memory_mb: int) -> dict:
    """``grade_notebook``'s ``timeout`` and ``memory_mb`` from ``--grade-timeout`` (as ``--timeout``: S or ID=S,
    repeated; none gives each exercise its own) and ``--grade-memory-mb`` (0: no limit), parsed by
    ``GradeOptions`` as ``course-il grade`` parses its options; a bad one is a ``pytest.UsageError``."""
    import argparse

    from autograder.grading.options import GradeOptions

    try:
        options = GradeOptions.from_args(argparse.Namespace(timeout=timeout, memory_mb=memory_mb))
    except ValueError as exc:
        message = str(exc).replace("--timeout", "--grade-timeout").replace("--memory-mb", "--grade-memory-mb")
        raise pytest.UsageError(message) from None
    kwargs = options.grade_kwargs()
    return {"timeout": kwargs["timeout"], "memory_mb": kwargs["memory_mb"]}


@pytest.fixture(scope="session")
def grade_exercise(request: pytest.FixtureRequest):
    """``grade_exercise(path, exercise) -> ExerciseResult``, recorded for the points summary."""
    from autograder.grading import grade_notebook

    limits = grading_limits(request.config.getoption("--grade-timeout"), request.config.getoption("--grade-memory-mb"))

    def grade(path: Path, exercise):
        result = grade_notebook(path, **limits, exercise_ids=[exercise.id]).results[0]
        request.config.stash[_RESULTS].append((path, result))
        return result

    return grade


def pytest_terminal_summary(terminalreporter, exitstatus: int, config: pytest.Config) -> None:
    from autograder.grading.report import score_rows
    from autograder.grading.runner import NotebookResult
    from course_il.evaluate import format_table

    results = config.stash.get(_RESULTS, [])
    if not results:
        return
    terminalreporter.section("points")
    by_file: dict[Path, list] = {}
    for path, result in results:
        by_file.setdefault(path, []).append(result)
    for path, rows in by_file.items():
        graded = NotebookResult(path, rows[0].exercise.notebook, rows, seconds=sum(r.seconds for r in rows))
        terminalreporter.write_line(str(path))
        table = format_table(score_rows(graded), ["exercise", "points", "score", "status"],
                             formats={"points": "g", "score": "g"})
        for line in table.splitlines():
            terminalreporter.write_line("  " + line)
