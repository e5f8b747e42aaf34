"""Grade notebook 07 (diffusion policy on PushT): ``pytest autograder --submission PATH``.

One test per exercise of the contract; each runs in the sandboxed grader of
``course-il grade``, so both front ends give the same verdicts and points.
"""

from __future__ import annotations

import pytest

from autograder import contract
from autograder.frontend import grade_submissions

NOTEBOOK = "07_pusht"


@pytest.mark.parametrize("exercise", contract.exercises(NOTEBOOK), ids=lambda ex: ex.id)
def test_exercise(exercise: contract.Exercise, submissions, grade_exercise) -> None:
    grade_submissions(NOTEBOOK, exercise, submissions, grade_exercise)
