"""Notebook 02 end to end through both graders: the solution gets every auto-graded point, the release none.

The nbgrader assertions read the session's shared course directory of notebook 02 (``autograded_notebook``,
tests/nbgrader_course.py: generate_assignment, the solved release with its experiments and the untouched one
without, autograde), whose executed solution is also tests/notebooks/test_notebooks.py's run of the notebook;
``course-il grade`` (the sandboxed runner) grades the solution and the release.
"""

from __future__ import annotations

import json

import pytest

from autograder import contract
from autograder.grading import grade_notebook, release
from wrong.build import ROOT

pytestmark = [pytest.mark.requires_solutions("02_gaussian_mixtures")]

ASSIGNMENT = "02_gaussian_mixtures"
SOLUTION = ROOT / "solutions" / f"{ASSIGNMENT}.ipynb"
RELEASE = ROOT / "notebooks" / f"{ASSIGNMENT}.ipynb"


def test_contract_matches_the_notebook() -> None:
    nb = json.loads(SOLUTION.read_text(encoding="utf-8"))
    points = {c["metadata"]["nbgrader"]["grade_id"]: c["metadata"]["nbgrader"].get("points")
              for c in nb["cells"] if c.get("metadata", {}).get("nbgrader", {}).get("grade") and c["cell_type"] == "code"}
    assert points == {ex.grade_id: ex.points for ex in contract.exercises(ASSIGNMENT)}
    assert contract.total_points(ASSIGNMENT) == 10
    text = RELEASE.read_text(encoding="utf-8")
    assert "BEGIN SOLUTION" not in text and "HIDDEN TESTS" not in text and "logsumexp(log_w" not in text


def test_release_scores_0_and_says_not_done() -> None:
    result = grade_notebook(RELEASE)
    assert result.score == 0 and result.max_score == 10
    for r in result.results:
        assert r.status != "passed" and "not implemented yet" in r.message, (r.exercise.id, r.message)


@pytest.mark.slow
def test_solution_scores_100_percent_with_course_il_grade() -> None:
    result = grade_notebook(SOLUTION)
    assert [(r.exercise.id, r.status) for r in result.results] == [(ex.id, "passed") for ex in contract.exercises(ASSIGNMENT)]
    assert result.score == result.max_score == 10


@pytest.mark.slow
@pytest.mark.requires_nbgrader
def test_nbgrader_round_trip(autograded_notebook) -> None:
    course = autograded_notebook(ASSIGNMENT).course
    released = course / "release" / ASSIGNMENT / f"{ASSIGNMENT}.ipynb"
    ours, theirs = json.loads(RELEASE.read_text()), json.loads(released.read_text())
    assert [c.get("id") for c in ours["cells"]] == [c.get("id") for c in theirs["cells"]]
    solved = release.cell_grades(course, ASSIGNMENT, "solved")
    untouched = release.cell_grades(course, ASSIGNMENT, "untouched")
    for ex in contract.exercises(ASSIGNMENT):
        assert solved[ex.grade_id] == (ex.points, ex.points), ex.grade_id
        assert untouched[ex.grade_id] == (0.0, ex.points), ex.grade_id
    rows = {r["student_id"]: r for r in release.export_grades(course) if r["assignment"] == ASSIGNMENT}
    assert float(rows["solved"]["score"]) == pytest.approx(10)
    assert float(rows["untouched"]["score"]) == 0.0
    assert float(rows["solved"]["max_score"]) == pytest.approx(13)  # + the written answer of 3 points
