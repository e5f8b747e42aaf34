"""nbgrader end to end: generate_assignment, submissions, autograde, export; and the same points from
``course-il grade`` on partly broken notebooks.

A submission that is the solution (pasted into the release, as a student would)
gets every auto-graded point; the untouched release gets none; no errors. The
manually graded written answers are left to the instructor: nbgrader scores an
unchanged answer placeholder as 0 and leaves a changed one ungraded.

The solved and untouched submissions are those of the session's shared course
directory (``autograded_01``, tests/conftest.py and tests/nbgrader_course.py), autograded once for
this test and the feedback tests.

A notebook with one broken cell loses the exercises that cell defines and no
other, in nbgrader (which runs every cell and keeps going) and in
``course-il grade`` (which loads, per exercise, only what it needs): the corpus
below is graded by both, in one ``nbgrader autograde`` run.
"""

from __future__ import annotations

import copy
import json
import time
from pathlib import Path

import pytest

from autograder import contract
from autograder.grading import grade_notebook, release
from wrong.build import RELEASE_01, SOLUTION_01, solution_sources, solved_release

pytestmark = [pytest.mark.requires_solutions, pytest.mark.requires_nbgrader]  # the reference notebook is the corpus's base

ASSIGNMENT = "01_behavior_cloning"


def _broken(dest: Path, cells: dict[str, str], experiment: str | None = None) -> Path:
    """The solved release with some exercise cells replaced, and its experiment cells (the code cells
    nbgrader does not grade or lock) dropped, so autograde does not train the notebook's experiments;
    ``experiment`` is kept as the one experiment cell (it may be broken too)."""
    nb = json.loads(solved_release(dest).read_text(encoding="utf-8"))
    out = []
    for cell in nb["cells"]:
        nbg = cell.get("metadata", {}).get("nbgrader", {})
        if cell["cell_type"] == "code" and not nbg:
            if experiment is not None:
                cell = copy.deepcopy(cell)
                cell["source"], experiment = experiment, None
                out.append(cell)
            continue
        if nbg.get("grade_id") in cells:
            cell["source"] = cells[nbg["grade_id"]]
        out.append(cell)
    nb["cells"] = out
    dest.write_text(json.dumps(nb, indent=1), encoding="utf-8")
    return dest


def _corpus(tmp: Path) -> dict[str, tuple[Path, dict[str, float]]]:
    """name -> (notebook, points per nbgrader test cell that both front ends must give)."""
    src = solution_sources()
    loss, fit = src["mse_bc_loss"], src["fit"]
    cases = {
        # the issue's case: a missing ':' in fit's cell only (and a broken experiment cell, which costs nothing)
        "fit_syntax_error": ({"fit": fit.replace("for _ in range(n_steps):", "for _ in range(n_steps)")},
                             "run_bc(\"one\"", {"test_mse_bc_loss": 3, "test_fit": 0, "test_bc_integration": 0}),
        "loss_syntax_error": ({"mse_bc_loss": loss.replace("def mse_bc_loss(", "def mse_bc_loss(policy obs, ", 1)},
                              None, {"test_mse_bc_loss": 0, "test_fit": 4, "test_bc_integration": 0}),
        # raises after its def: the function exists, in Jupyter as in the grader
        "loss_cell_raises_after_def": ({"mse_bc_loss": loss + "\n\nprint(undefined_name)\n"}, None,
                                       {"test_mse_bc_loss": 3, "test_fit": 4, "test_bc_integration": 3}),
        # raises before its def: the function never exists
        "fit_cell_raises_before_def": ({"fit": "undefined_helper()\n\n" + fit}, None,
                                       {"test_mse_bc_loss": 3, "test_fit": 0, "test_bc_integration": 0}),
    }
    return {name: (_broken(tmp / name / f"{ASSIGNMENT}.ipynb", cells, experiment), points)
            for name, (cells, experiment, points) in cases.items()}


@pytest.mark.slow
def test_nbgrader_round_trip_and_partly_broken_notebooks(tmp_path: Path, autograded_01: Path) -> None:
    t0 = time.perf_counter()
    shared = autograded_01
    released = shared / "release" / ASSIGNMENT / f"{ASSIGNMENT}.ipynb"
    # nbgrader's own release and the committed one agree except for the named stubs
    ours = json.loads(RELEASE_01.read_text())
    theirs = json.loads(released.read_text())
    assert [c.get("id") for c in ours["cells"]] == [c.get("id") for c in theirs["cells"]]
    locked = lambda nb: [(c["id"], "".join(c["source"]), c["metadata"]["nbgrader"].get("checksum"))
                         for c in nb["cells"] if c.get("metadata", {}).get("nbgrader", {}).get("locked")]
    assert locked(ours) == locked(theirs)

    rows = {r["student_id"]: r for r in release.export_grades(shared)}
    auto = contract.total_points(ASSIGNMENT)
    solved = release.cell_grades(shared, ASSIGNMENT, "solved")
    untouched = release.cell_grades(shared, ASSIGNMENT, "untouched")
    for ex in contract.exercises(ASSIGNMENT):
        assert solved[ex.grade_id] == (ex.points, ex.points), ex.grade_id
        assert untouched[ex.grade_id] == (0.0, ex.points), ex.grade_id
    assert float(rows["solved"]["score"]) == pytest.approx(auto)
    assert float(rows["untouched"]["score"]) == 0.0
    assert float(rows["solved"]["max_score"]) == pytest.approx(auto + 4)  # + two written answers of 2 points

    # the executed solution has no error and nothing on stderr in any test cell
    graded = json.loads((shared / "autograded" / "solved" / ASSIGNMENT / f"{ASSIGNMENT}.ipynb").read_text())
    for cell in graded["cells"]:
        if cell.get("metadata", {}).get("nbgrader", {}).get("grade") and cell["cell_type"] == "code":
            kinds = [(o["output_type"], o.get("name")) for o in cell["outputs"]]
            assert ("error", None) not in kinds and ("stream", "stderr") not in kinds, cell["metadata"]["nbgrader"]
            assert any("passed" in "".join(o.get("text", "")) for o in cell["outputs"]), cell["metadata"]["nbgrader"]
    # the untouched release: each check cell says in one line that its exercise is not done yet
    graded = json.loads((shared / "autograded" / "untouched" / ASSIGNMENT / f"{ASSIGNMENT}.ipynb").read_text())
    for cell in graded["cells"]:
        if cell.get("metadata", {}).get("nbgrader", {}).get("grade") and cell["cell_type"] == "code":
            errors = [o for o in cell["outputs"] if o["output_type"] == "error"]
            assert len(errors) == 1 and errors[0]["ename"] == "ExerciseNotDone", cell["metadata"]["nbgrader"]
            assert len(errors[0]["traceback"]) == 1 and "not implemented yet" in errors[0]["traceback"][0]

    # partly broken notebooks, autograded in a course of their own: the same points per exercise from both front ends
    course = release.make_course_dir(tmp_path / "course", [SOLUTION_01])
    release.generate_assignment(course, ASSIGNMENT)
    corpus = _corpus(tmp_path / "corpus")
    for name, (path, _) in corpus.items():
        release.submit(course, ASSIGNMENT, name, path)
    release.autograde(course, ASSIGNMENT)
    by_cell = {ex.grade_id: ex for ex in contract.exercises(ASSIGNMENT)}
    for name, (path, want) in corpus.items():
        nbgrader_points = {gid: score for gid, (score, _) in release.cell_grades(course, ASSIGNMENT, name).items()
                           if gid in by_cell}
        ours = {r.exercise.grade_id: r.score for r in grade_notebook(path).results}
        assert nbgrader_points == want, (name, "nbgrader autograde", nbgrader_points)
        assert ours == want, (name, "course-il grade", ours)
    print(f"nbgrader round trip and {len(corpus)} partly broken notebooks: {time.perf_counter() - t0:.1f} s")
