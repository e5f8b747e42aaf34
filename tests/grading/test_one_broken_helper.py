"""One mistake costs one exercise: a notebook with one broken helper keeps every other exercise's points.

Notebook 04 with the solution everywhere but ``q_sample``, which forgets the
trailing dimension of ``alphas_cumprod[t]`` (corpus ``q_no_trailing_dim``: every
call with D > 1 raises a shape error). ``diffusion_loss`` calls ``q_sample`` and
the integration check trains through it; both are graded with the grader's
stand-in for ``q_sample`` (``autograder.core.install_stand_ins``), so only
``q_sample``'s 2 points are lost, in ``course-il grade`` (the sandboxed runner)
and in ``nbgrader autograde`` (the notebook's own test cells, hidden tests
included).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from autograder import contract
from autograder.grading import grade_notebook, release
from nbgrader_course import without_experiments
from wrong.build import ROOT, replace_cells, solution_sources
from wrong.corpus_04 import CORPUS

pytestmark = [pytest.mark.requires_solutions("04_diffusion"), pytest.mark.slow]

NOTEBOOK = "04_diffusion"
BROKEN = "q_sample"
WRONG = next(w for w in CORPUS if w.name == "q_no_trailing_dim")


def _submission(dest: Path) -> Path:
    """The release with the solutions pasted in, but the wrong ``q_sample``, without the experiment cells."""
    cells = {**solution_sources(ROOT / "solutions" / f"{NOTEBOOK}.ipynb"), WRONG.cell: WRONG.source}
    return without_experiments(replace_cells(ROOT / "notebooks" / f"{NOTEBOOK}.ipynb", dest, cells))


def test_course_il_grade_costs_only_the_broken_exercise(tmp_path: Path) -> None:
    result = grade_notebook(_submission(tmp_path / f"{NOTEBOOK}.ipynb"))
    by_id = {r.exercise.id: r for r in result.results}
    broken = by_id.pop(f"04.{BROKEN}")
    assert broken.score == 0 and broken.status in ("failed", "error"), (broken.status, broken.message)
    for ex_id, r in by_id.items():
        assert (r.status, r.score) == ("passed", r.max_score), (ex_id, r.status, r.message)
    assert result.score == contract.total_points(NOTEBOOK) - broken.max_score


@pytest.mark.requires_nbgrader
def test_nbgrader_autograde_costs_only_the_broken_exercise(tmp_path: Path) -> None:
    course = release.make_course_dir(tmp_path / "course", [ROOT / "solutions" / f"{NOTEBOOK}.ipynb"])
    release.generate_assignment(course, NOTEBOOK)
    release.submit(course, NOTEBOOK, "broken", _submission(tmp_path / "broken" / f"{NOTEBOOK}.ipynb"))
    release.autograde(course, NOTEBOOK)
    grades = release.cell_grades(course, NOTEBOOK, "broken")
    for ex in contract.exercises(NOTEBOOK):
        want = 0.0 if ex.functions == (BROKEN,) else float(ex.points)
        assert grades[ex.grade_id] == (want, ex.points), (ex.grade_id, grades[ex.grade_id])
