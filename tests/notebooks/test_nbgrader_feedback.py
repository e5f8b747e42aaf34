"""The course directory's ``nbgrader_config.py``, and ``nbgrader generate_feedback`` end to end.

The config (``autograder/nbgrader_config.py``, which ``course-il assign --course-dir`` and every
nbgrader run of the kit use): traitlets silently ignores an option whose name is misspelt, so each
option is checked to be a configurable trait of an nbgrader class, loaded by nbgrader's own
machinery, and taken by an instance of that class with the value written.

A cell that runs forever is interrupted at the config's time limit, scores 0 with the config's
message, and the cells after it still run and score.

The feedback (``autograded_01``, see ``tests/nbgrader_course.py``): one HTML page per student with the
total and each cell's score, the untouched release's page saying which exercises are not done yet,
and a warning written to file descriptor 2 during a check costing no point (``IgnorePattern``).
"""

from __future__ import annotations

import html
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from autograder import contract
from autograder.grading import release
from nbgrader_course import (ASSIGNMENT, STUDENTS, WARNING_LINE, nbgrader_classes, solved_without_experiments,
                             unknown_options)

nbgrader = pytest.importorskip("nbgrader")


def _load(course: Path):
    """The config as nbgrader reads a course directory's ``nbgrader_config.py`` (traitlets' loader, with
    ``__file__`` set to the file, as ``nbgrader ... --course-dir`` does)."""
    from traitlets.config.loader import PyFileConfigLoader

    return PyFileConfigLoader("nbgrader_config.py", path=str(course)).load_config()


@pytest.fixture(scope="module")
def course_config(tmp_path_factory: pytest.TempPathFactory):
    course = tmp_path_factory.mktemp("config") / "course"
    release.make_course_dir(course, [])
    return course, _load(course)


def test_config_options_are_all_known_to_nbgrader(course_config) -> None:
    _, cfg = course_config
    known = nbgrader_classes()
    assert cfg, "the config set nothing"
    assert unknown_options(cfg) == []
    for section, options in cfg.items():
        assert section in known, f"{section}: not a configurable class of nbgrader {nbgrader.__version__}"
        for option, value in options.items():
            owners = [cls for cls in known[section] if option in cls.class_traits(config=True)]
            assert owners, f"{section}.{option}: no such option in nbgrader {nbgrader.__version__} (traitlets would ignore it)"
            # the class takes the value as written (a wrong type would raise TraitError here)
            instance = owners[0](config=cfg)
            assert getattr(instance, option) == (str(Path(value).resolve()) if option == "root" else value), (section, option)


def test_config_values(course_config) -> None:
    course, cfg = course_config
    course = course.resolve()
    assert cfg.CourseDirectory.course_id == release.COURSE_ID
    assert Path(cfg.CourseDirectory.root) == course  # relative to the file: the course directory can move
    assert cfg.CourseDirectory.db_url == f"sqlite:///{course / 'gradebook.db'}"
    # the stubs the release is built with (course-il assign --check compares the release byte for byte)
    assert cfg.ClearSolutions.code_stub == {"python": "# YOUR CODE HERE\n" + release.NBGRADER_STUB}
    assert cfg.ClearSolutions.text_stub == release.TEXT_STUB
    assert cfg.Execute.timeout == 120 and cfg.Execute.interrupt_on_timeout
    assert str(cfg.Execute.timeout) in cfg.Execute.error_on_timeout["traceback"][0]
    # the stderr filter drops warnings, Python's and C's, and nothing else
    pattern = re.compile(cfg.IgnorePattern.pattern)
    assert cfg.IgnorePattern.enabled
    for line in ("/x/y.py:3: UserWarning: broadcasting\n  warnings.warn(msg)\n", WARNING_LINE + "\n",
                 "[W1215 06:31:16.1 42 NNPACK.cpp:61] Could not initialize NNPACK! Reason: Unsupported hardware.\n"):
        assert pattern.search(line), line
    for line in ("Traceback (most recent call last):\n", "AssertionError: fit: loss did not decrease\n", "100%|###|\n"):
        assert not pattern.search(line), line


def test_nbgrader_reads_the_config_without_warnings(tmp_path: Path) -> None:
    """A real nbgrader command, run from another folder with --course-dir: it takes the course's
    gradebook path from the config and warns about no option."""
    course = release.make_course_dir(tmp_path / "course", [])
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    proc = subprocess.run([sys.executable, "-m", "nbgrader", "db", "student", "add", "alice", "--course-dir", str(course)],
                          cwd=elsewhere, env=release.nbgrader_env(), capture_output=True, text=True, timeout=120)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log
    assert "not recognized" not in log and "Did you mean" not in log, log
    assert (course / "gradebook.db").is_file() and not (elsewhere / "gradebook.db").exists(), log


def _text(path: Path) -> str:
    """The visible text of an HTML page, whitespace collapsed."""
    page = re.sub(r"<(script|style)\b.*?</\1>", " ", path.read_text(encoding="utf-8"), flags=re.S)
    return re.sub(r"\s+", " ", html.unescape(re.sub(r"<[^>]+>", " ", page)))


@pytest.mark.slow
@pytest.mark.requires_solutions
@pytest.mark.requires_nbgrader
def test_feedback_per_student(autograded_01: Path) -> None:
    course = autograded_01
    auto = contract.total_points(ASSIGNMENT)
    total = auto + 4  # and two written answers of 2 points, not graded yet (nbgrader shows them as 0)
    pages = {s: course / "feedback" / s / ASSIGNMENT / f"{ASSIGNMENT}.html" for s in STUDENTS}
    assert all(p.is_file() for p in pages.values()), sorted(str(p) for p in (course / "feedback").rglob("*"))
    text = {s: _text(p) for s, p in pages.items()}
    scores = {s: re.findall(r"Score: (\d+(?:\.\d+)?) / (\d+(?:\.\d+)?)", t) for s, t in text.items()}
    exercises = contract.exercises(ASSIGNMENT)

    # the page opens with the total, then one score per graded cell, in notebook order
    assert scores["solved"][0] == (f"{auto:.1f}", f"{total:.1f}")
    assert scores["untouched"][0] == ("0.0", f"{total:.1f}")
    for ex in exercises:
        assert (f"{ex.points:.1f}", f"{ex.points:.1f}") in scores["solved"], ex.grade_id
        assert ("0.0", f"{ex.points:.1f}") in scores["untouched"], ex.grade_id
    # the untouched release: every check says, in its own words, which exercise is not done
    for ex in exercises:
        names = " and ".join(f"`{n}`" for n in ex.functions)
        assert f"ExerciseNotDone: {names} {'is' if len(ex.functions) == 1 else 'are'} not implemented yet" in text["untouched"], ex.grade_id
    assert "passed" in text["solved"] and "ExerciseNotDone" not in text["solved"]
    # a warning on file descriptor 2 during a check costs nothing: the stderr filter removed it
    # (without it, nbgrader gives test_mse_bc_loss and test_bc_integration 0 points: tried)
    assert scores["warns"][0] == (f"{auto:.1f}", f"{total:.1f}")
    grades = release.cell_grades(course, ASSIGNMENT, "warns")
    assert {ex.grade_id: grades[ex.grade_id][0] for ex in exercises} == {ex.grade_id: ex.points for ex in exercises}
    graded = json.loads((course / "autograded" / "warns" / ASSIGNMENT / f"{ASSIGNMENT}.ipynb").read_text(encoding="utf-8"))
    checks = [c for c in graded["cells"] if c["metadata"].get("nbgrader", {}).get("grade") and c["cell_type"] == "code"]
    assert checks and all(o.get("name") != "stderr" for c in checks for o in c["outputs"])
    said = ["".join("".join(o.get("text", "")) for o in c["outputs"]) for c in checks]
    assert all("passed" in text for text in said) and "all hidden checks passed" in said[0], said


@pytest.mark.slow
@pytest.mark.requires_solutions
@pytest.mark.requires_nbgrader
def test_a_cell_that_runs_forever_costs_that_cell_only(tmp_path: Path) -> None:
    """An endless loop in ``mse_bc_loss``: its two check cells hit the time limit (lowered to 10 s here,
    from the command line, as an instructor can) and score 0 with the config's message; the kernel
    survives the interrupt, so ``test_fit`` between them still gets its points."""
    from wrong.build import SOLUTION_01, solution_sources

    loss = solution_sources()["mse_bc_loss"]
    endless = loss.replace('"""\n', '"""\n    while True:\n        pass\n', 1)
    course = release.make_course_dir(tmp_path / "course", [SOLUTION_01])
    release.generate_assignment(course, ASSIGNMENT)
    release.submit(course, ASSIGNMENT, "loops", solved_without_experiments(tmp_path / "loops.ipynb", {"mse_bc_loss": endless}))
    proc = subprocess.run([sys.executable, "-m", "nbgrader", "autograde", ASSIGNMENT, "--create", "--force",
                           "--Execute.timeout=10"], cwd=course, env=release.nbgrader_env(), capture_output=True,
                          text=True, timeout=600)
    log = proc.stdout + proc.stderr
    # nbgrader logs the timeouts as errors, and nothing else
    assert proc.returncode == 0 and log.count("Timeout waiting for execute reply (10s)") == 2, log[-3000:]
    assert [l for l in log.splitlines() if "ERROR]" in l and "Timeout waiting" not in l and "Interrupting kernel" not in l] == []
    points = {gid: score for gid, (score, _) in release.cell_grades(course, ASSIGNMENT, "loops").items()}
    assert (points["test_mse_bc_loss"], points["test_fit"], points["test_bc_integration"]) == (0, 4, 0), points
    graded = json.loads((course / "autograded" / "loops" / ASSIGNMENT / f"{ASSIGNMENT}.ipynb").read_text(encoding="utf-8"))
    cells = {c["metadata"]["nbgrader"]["grade_id"]: c for c in graded["cells"] if c["metadata"].get("nbgrader", {}).get("grade_id")}
    errors = [o for o in cells["test_mse_bc_loss"]["outputs"] if o["output_type"] == "error"]
    assert errors and errors[-1]["ename"] == "CellTimeoutError", cells["test_mse_bc_loss"]["outputs"]
    assert "Execute.timeout in nbgrader_config.py" in errors[-1]["traceback"][0]
