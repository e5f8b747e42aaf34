"""Grade notebook 04 (diffusion policies): ``pytest autograder --submission PATH``.

One test per exercise of the contract; each runs in the sandboxed grader of
``course-il grade``, so both front ends give the same verdicts and points.
"""

from __future__ import annotations

import pytest

from autograder import contract

NOTEBOOK = "04_diffusion"


@pytest.mark.parametrize("exercise", contract.exercises(NOTEBOOK), ids=lambda ex: ex.id)
def test_exercise(exercise: contract.Exercise, submissions, grade_exercise) -> None:
    failures = []
    for path in submissions(NOTEBOOK):
        result = grade_exercise(path, exercise)
        if result.status != "passed":
            failures.append(f"{path}: {exercise.id} ({exercise.function}) {result.score:g}/{result.max_score:g} "
                            f"points: {result.status}\n{result.message}")
    if failures:
        pytest.fail("\n\n".join(failures), pytrace=False)
