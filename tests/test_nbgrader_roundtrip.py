"""nbgrader end to end: generate_assignment, two submissions, autograde, export.

A submission that is the solution (pasted into the release, as a student would)
gets every auto-graded point; the untouched release gets none; no errors. The
manually graded written answers are left to the instructor: nbgrader scores an
unchanged "YOUR ANSWER HERE" as 0 and leaves a changed one ungraded.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from autograder import contract
from autograder.grading import release
from wrong.build import RELEASE_01, SOLUTION_01, solved_release

ASSIGNMENT = "01_behavior_cloning"


@pytest.mark.slow
def test_nbgrader_round_trip(tmp_path: Path) -> None:
    t0 = time.perf_counter()
    course = release.make_course_dir(tmp_path / "course", [SOLUTION_01])
    released = release.generate_assignment(course, ASSIGNMENT) / f"{ASSIGNMENT}.ipynb"
    # nbgrader's own release and the committed one agree except for the named stubs
    ours = json.loads(RELEASE_01.read_text())
    theirs = json.loads(released.read_text())
    assert [c.get("id") for c in ours["cells"]] == [c.get("id") for c in theirs["cells"]]
    locked = lambda nb: [(c["id"], "".join(c["source"]), c["metadata"]["nbgrader"].get("checksum"))
                         for c in nb["cells"] if c.get("metadata", {}).get("nbgrader", {}).get("locked")]
    assert locked(ours) == locked(theirs)

    release.submit(course, ASSIGNMENT, "solved", solved_release(tmp_path / "solved.ipynb"))
    release.submit(course, ASSIGNMENT, "untouched", RELEASE_01)
    release.autograde(course, ASSIGNMENT)
    rows = {r["student_id"]: r for r in release.export_grades(course)}
    auto = contract.total_points(ASSIGNMENT)

    solved = release.cell_grades(course, ASSIGNMENT, "solved")
    untouched = release.cell_grades(course, ASSIGNMENT, "untouched")
    for ex in contract.exercises(ASSIGNMENT):
        assert solved[ex.grade_id] == (ex.points, ex.points), ex.grade_id
        assert untouched[ex.grade_id] == (0.0, ex.points), ex.grade_id
    assert float(rows["solved"]["score"]) == pytest.approx(auto)
    assert float(rows["untouched"]["score"]) == 0.0
    assert float(rows["solved"]["max_score"]) == pytest.approx(auto + 4)  # + two written answers of 2 points

    # the executed solution has no error and nothing on stderr in any test cell
    graded = json.loads((course / "autograded" / "solved" / ASSIGNMENT / f"{ASSIGNMENT}.ipynb").read_text())
    for cell in graded["cells"]:
        if cell.get("metadata", {}).get("nbgrader", {}).get("grade") and cell["cell_type"] == "code":
            kinds = [(o["output_type"], o.get("name")) for o in cell["outputs"]]
            assert ("error", None) not in kinds and ("stream", "stderr") not in kinds, cell["metadata"]["nbgrader"]
            assert any("passed" in "".join(o.get("text", "")) for o in cell["outputs"]), cell["metadata"]["nbgrader"]
    print(f"nbgrader round trip: {time.perf_counter() - t0:.1f} s")
