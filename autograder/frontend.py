"""The pytest front end's one test body, shared by ``autograder/test_NN_*.py`` (one file per notebook)."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from autograder import contract
from autograder.core import in_terminal


def grade_submissions(notebook: str, exercise: contract.Exercise, submissions: Callable, grade_exercise: Callable) -> None:
    """Grade ``exercise`` in every submission of ``notebook`` with the sandboxed grader; fail with each message."""
    failures = []
    for path in submissions(notebook):
        result = grade_exercise(path, exercise)
        if result.status != "passed":
            status = "not done" if result.summary.startswith("not done") else result.status
            failures.append(f"{path}: {exercise.id} ({exercise.function}) {result.score:g}/{result.max_score:g} "
                            f"points: {status}\n{in_terminal(result.message, exercise.notebook, exercise.functions)}")
    if failures:
        pytest.fail("\n\n".join(failures), pytrace=False)
