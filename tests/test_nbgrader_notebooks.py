"""nbgrader end to end for notebooks 03 to 07 (01 has its own, with broken cells; 02 in test_gmm_grading): the solution pasted into the release gets every auto-graded
point, the untouched release none, and ``course-il grade`` agrees. Experiment cells are dropped from the
submissions so that autograde runs only the exercises and their test cells."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from autograder import contract
from autograder.grading import grade_notebook, release
from wrong.build import ROOT, replace_cells, solution_sources

pytestmark = pytest.mark.requires_solutions
NOTEBOOKS = ("03_autoregressive", "04_diffusion", "05_covariate_shift", "06_dagger", "07_pusht")


def _without_experiments(path: Path) -> Path:
    nb = json.loads(path.read_text(encoding="utf-8"))
    nb["cells"] = [c for c in nb["cells"] if not (c["cell_type"] == "code" and not c.get("metadata", {}).get("nbgrader"))]
    path.write_text(json.dumps(nb, indent=1), encoding="utf-8")
    return path


@pytest.mark.slow
@pytest.mark.parametrize("name", NOTEBOOKS)
def test_nbgrader_round_trip(name: str, tmp_path: Path) -> None:
    solution, committed = ROOT / "solutions" / f"{name}.ipynb", ROOT / "notebooks" / f"{name}.ipynb"
    course = release.make_course_dir(tmp_path / "course", [solution])
    released = release.generate_assignment(course, name) / f"{name}.ipynb"
    assert released.exists()
    solved = _without_experiments(replace_cells(committed, tmp_path / "solved" / f"{name}.ipynb",
                                                solution_sources(solution)))
    untouched = _without_experiments(replace_cells(committed, tmp_path / "untouched" / f"{name}.ipynb", {}))
    release.submit(course, name, "solved", solved)
    release.submit(course, name, "untouched", untouched)
    release.autograde(course, name)
    points = {ex.grade_id: ex.points for ex in contract.exercises(name)}
    got = {gid: s for gid, (s, _) in release.cell_grades(course, name, "solved").items() if gid in points}
    assert got == points
    got = {gid: s for gid, (s, _) in release.cell_grades(course, name, "untouched").items() if gid in points}
    assert got == {gid: 0 for gid in points}
    # the sandboxed grader gives the same points (a generous timeout: 04's integration check trains for about
    # 30 s alone, and a loaded machine must not turn that into a timeout here)
    result = grade_notebook(solved, timeout=180)
    assert result.score == sum(points.values()), [(r.exercise.id, r.summary) for r in result.results]
    assert grade_notebook(untouched).score == 0
