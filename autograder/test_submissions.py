"""Grade submissions: ``pytest autograder --submission PATH`` (or ``python -m autograder --submission PATH``).

One test per exercise of the contract, every notebook's (``-k 01.fit`` picks one; a notebook with no
submission among the paths is skipped); each runs in the sandboxed grader of ``course-il grade``, so both
front ends give the same verdicts and points.
"""

from __future__ import annotations

from collections.abc import Callable

import pytest

from autograder import contract
from autograder.core import in_terminal


@pytest.mark.parametrize("exercise", contract.exercises(), ids=lambda ex: ex.id)
def test_exercise(exercise: contract.Exercise, submissions: Callable, grade_exercise: Callable) -> None:
    """Grade ``exercise`` in every submission of its notebook with the sandboxed grader; fail with each message."""
    failures = []
    for path in submissions(exercise.notebook):
        result = grade_exercise(path, exercise)
        if result.status != "passed":
            status = "not done" if result.summary.startswith("not done") else result.status
            failures.append(f"{path}: {exercise.id} ({exercise.function}) {result.score:g}/{result.max_score:g} "
                            f"points: {status}\n{in_terminal(result.message, exercise.notebook, exercise.functions)}")
    if failures:
        pytest.fail("\n\n".join(failures), pytrace=False)
