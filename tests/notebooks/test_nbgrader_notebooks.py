"""nbgrader end to end for notebooks 03 to 07 (01 has its own, with broken cells; 02 in test_gmm_grading): the solution pasted into the release gets every auto-graded
point, the untouched release none, and ``course-il grade`` agrees.

The course directory is the session's shared one (``autograded_notebook``, tests/nbgrader_course.py):
the solved submission keeps its experiment cells, and its executed copy is also the solution notebook's
top-to-bottom run of tests/notebooks/test_notebooks.py; the untouched one has its experiment cells dropped."""

from __future__ import annotations

import json

import pytest

from autograder import contract
from autograder.grading import grade_notebook, release
from wrong.build import ROOT

pytestmark = [pytest.mark.requires_solutions, pytest.mark.requires_nbgrader]
NOTEBOOKS = ("03_autoregressive", "04_diffusion", "05_covariate_shift", "06_dagger", "07_pusht")


@pytest.mark.slow
@pytest.mark.parametrize("name", NOTEBOOKS)
def test_nbgrader_round_trip(name: str, autograded_notebook) -> None:
    shared = autograded_notebook(name)
    course = shared.course
    released = course / "release" / name / f"{name}.ipynb"
    assert released.exists()
    # nbgrader's release and the committed one have the same cells (the solved submission is built on the latter)
    ours = json.loads((ROOT / "notebooks" / f"{name}.ipynb").read_text(encoding="utf-8"))
    assert [c.get("id") for c in ours["cells"]] == [c.get("id") for c in json.loads(released.read_text())["cells"]]
    points = {ex.grade_id: ex.points for ex in contract.exercises(name)}
    got = {gid: s for gid, (s, _) in release.cell_grades(course, name, "solved").items() if gid in points}
    assert got == points
    got = {gid: s for gid, (s, _) in release.cell_grades(course, name, "untouched").items() if gid in points}
    assert got == {gid: 0 for gid in points}
    # the sandboxed grader gives the same points (a generous timeout: 04's integration check trains for about
    # 30 s alone, and a loaded machine must not turn that into a timeout here)
    result = grade_notebook(shared.solved, timeout=180)
    assert result.score == sum(points.values()), [(r.exercise.id, r.summary) for r in result.results]
    assert grade_notebook(shared.untouched).score == 0
