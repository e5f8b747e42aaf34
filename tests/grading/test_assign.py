"""``course-il assign``: the release is generated, deterministic, answer-free, and checked."""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import pytest

from autograder.core import EXPECTED_DIR, dumps_expected
from autograder.commands import assign as assign_cmd
from autograder.grading import release
from wrong.build import RELEASE_01, ROOT, SOLUTION_01


def run_assign(argv: list[str]) -> int:
    parser = argparse.ArgumentParser()
    assign_cmd.add_arguments(parser)
    return assign_cmd.run(parser.parse_args(argv))


def _solution_lines(path: Path) -> list[str]:
    """Every answer line of a solutions notebook, stripped: inside the BEGIN/END SOLUTION and HIDDEN
    TESTS markers, and every line of a manually graded answer cell (nbgrader replaces it whole)."""
    lines, inside = [], False
    for cell in json.loads(path.read_text())["cells"]:
        nbg = cell.get("metadata", {}).get("nbgrader", {})
        if cell["cell_type"] == "markdown" and nbg.get("solution"):
            lines += [line.strip() for line in "".join(cell["source"]).split("\n") if line.strip()]
            continue
        for line in "".join(cell["source"]).split("\n"):
            if "### BEGIN SOLUTION" in line or "### BEGIN HIDDEN TESTS" in line:
                inside = True
            elif "### END SOLUTION" in line or "### END HIDDEN TESTS" in line:
                inside = False
            elif inside and line.strip():
                lines.append(line.strip())
    return lines


def _leaks(answers: list[str], release_text: str) -> list[str]:
    # stripped on both sides: an answer line leaked at any indentation is still a leak
    released = {line.strip() for c in json.loads(release_text)["cells"] for line in "".join(c["source"]).split("\n")}
    return [line for line in answers if line in released]


@pytest.mark.requires_solutions
def test_committed_release_holds_no_answer_and_no_marker() -> None:
    text = RELEASE_01.read_text()
    for marker in release.FORBIDDEN_MARKERS:
        assert marker not in text
    answers = _solution_lines(SOLUTION_01)
    assert len(answers) > 20, "the solutions notebook has solution lines and written answers"
    assert _leaks(answers, text) == []
    assert release.marker_problems(ROOT / "notebooks") == []
    manual = [c for c in json.loads(text)["cells"]
              if c["cell_type"] == "markdown" and c.get("metadata", {}).get("nbgrader", {}).get("solution")]
    assert len(manual) == 2
    # the marked placeholder, nothing else: it says it is an answer cell and how to edit it
    assert ["".join(c["source"]) for c in manual] == [release.TEXT_STUB] * 2
    assert "YOUR ANSWER HERE" in release.TEXT_STUB and "Your answer" in release.TEXT_STUB


@pytest.mark.requires_solutions
def test_leak_check_catches_an_indented_answer_line() -> None:
    nb = json.loads(RELEASE_01.read_text())
    code = next(c for c in nb["cells"] if c["cell_type"] == "code" and c["metadata"].get("nbgrader", {}).get("solution"))
    answer = next(line for line in _solution_lines(SOLUTION_01) if line.startswith("loss = "))
    code["source"] = "".join(code["source"]) + "\n        " + answer  # 8 spaces deep, inside a loop
    assert _leaks(_solution_lines(SOLUTION_01), json.dumps(nb)) == [answer]


def test_committed_release_keeps_nbgrader_metadata_and_named_stubs() -> None:
    nb = json.loads(RELEASE_01.read_text())
    graded = [c for c in nb["cells"] if c.get("metadata", {}).get("nbgrader", {}).get("grade")]
    assert graded and all("checksum" in c["metadata"]["nbgrader"] for c in graded)
    tests = [c for c in graded if c["cell_type"] == "code"]
    assert all(c["metadata"]["nbgrader"]["locked"] and c["metadata"].get("editable") is False for c in tests)
    stubs = ["".join(c["source"]) for c in nb["cells"]
             if c["cell_type"] == "code" and c.get("metadata", {}).get("nbgrader", {}).get("solution")]
    assert any('NotImplementedError("exercise `fit`: not done yet")' in s for s in stubs)
    assert any('NotImplementedError("exercise `mse_bc_loss`: not done yet")' in s for s in stubs)
    assert all(not c.get("outputs") and c.get("execution_count") is None for c in nb["cells"] if c["cell_type"] == "code")


def test_normalise_leaves_checksummed_cells_alone() -> None:
    cell = {"cell_type": "code", "source": "raise NotImplementedError()", "outputs": [1], "execution_count": 3,
            "metadata": {"nbgrader": {"solution": True, "grade": True, "locked": False, "grade_id": "g", "points": 1,
                                      "checksum": "abc"}}}
    out = release.normalise_release({"cells": [cell]})["cells"][0]
    assert out["source"] == "raise NotImplementedError()" and out["outputs"] == [] and out["execution_count"] is None


def test_expected_json_is_byte_stable() -> None:
    checks = {"fit": {"visible": {"losses": [0.1 + 0.2, 1 / 3], "n": 2}}}
    a, b = dumps_expected("x", checks), dumps_expected("x", json.loads(dumps_expected("x", checks))["checks"])
    assert a == b and a.endswith("\n")
    assert json.loads(a)["checks"]["fit"]["visible"]["losses"] == [0.3, 0.333333333]


def test_compare_trees_tolerates_float_noise_only(tmp_path: Path) -> None:
    a, b, c = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "c.json"
    a.write_text(json.dumps({"x": [1.0, 2.0], "s": "same"}))
    b.write_text(json.dumps({"x": [1.0 + 1e-9, 2.0], "s": "same"}))
    c.write_text(json.dumps({"x": [1.001, 2.0], "s": "same"}))
    assert release.compare_trees({"e.json": a}, {"e.json": b}) == []
    assert "expected data differ" in release.compare_trees({"e.json": a}, {"e.json": c})[0]
    assert "missing from the repository" in release.compare_trees({"e.json": a}, {})[0]
    assert "not generated" in release.compare_trees({}, {"e.json": a})[0]


@pytest.mark.requires_nbgrader
def test_missing_solutions_folder_is_a_clear_error(tmp_path: Path, capsys) -> None:
    assert run_assign(["--solutions", str(tmp_path / "none"), "--out", str(tmp_path / "out"),
                       "--expected", str(tmp_path / "exp")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_expected_defaults_to_the_repository_folder_when_there_is_one(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert assign_cmd.default_expected_dir() == EXPECTED_DIR  # not a checkout: the installed package's
    (tmp_path / "autograder" / "expected").mkdir(parents=True)
    assert assign_cmd.default_expected_dir() == tmp_path / "autograder" / "expected"


@pytest.mark.requires_nbgrader
@pytest.mark.slow
@pytest.mark.requires_solutions
def test_assign_check_passes_on_the_committed_tree(capsys, monkeypatch) -> None:
    monkeypatch.chdir(ROOT)
    assert run_assign(["--check"]) == 0
    out = capsys.readouterr().out
    assert "up to date" in out
    assert f"compared {ROOT / 'notebooks'}/ and {ROOT / 'autograder' / 'expected'}/" in out  # says which folders


@pytest.mark.requires_nbgrader
@pytest.mark.requires_solutions
@pytest.mark.slow
def test_assign_is_deterministic_and_check_catches_drift(tmp_path: Path, capsys) -> None:
    sols = tmp_path / "solutions"
    sols.mkdir()
    shutil.copy(SOLUTION_01, sols / SOLUTION_01.name)
    out, exp = tmp_path / "notebooks", tmp_path / "expected"
    assert run_assign(["--solutions", str(sols), "--out", str(out), "--expected", str(exp)]) == 0
    first = {p.name: p.read_bytes() for p in [*out.iterdir(), *exp.iterdir()]}
    # the same numbers as the committed data, to the tolerance --check uses (another CPU or torch
    # version may differ in the last bits)
    assert release.compare_trees({"e.json": exp / "01_behavior_cloning.json"},
                                 {"e.json": EXPECTED_DIR / "01_behavior_cloning.json"}) == []
    assert (out / SOLUTION_01.name).read_bytes() == RELEASE_01.read_bytes()
    assert run_assign(["--solutions", str(sols), "--out", str(out), "--expected", str(exp)]) == 0
    assert first == {p.name: p.read_bytes() for p in [*out.iterdir(), *exp.iterdir()]}, "same bytes every time"
    capsys.readouterr()

    # drift: an edited release, a leaked marker, changed expected data
    nb = out / SOLUTION_01.name
    nb.write_text(nb.read_text().replace("YOUR ANSWER HERE", "### BEGIN SOLUTION\\nmy answer", 1))
    data = json.loads((exp / "01_behavior_cloning.json").read_text())
    data["checks"]["fit"]["visible"]["main"]["losses"][0] += 0.5
    (exp / "01_behavior_cloning.json").write_text(json.dumps(data))
    assert run_assign(["--check", "--solutions", str(sols), "--out", str(out), "--expected", str(exp)]) == 1
    err = capsys.readouterr().err
    assert "contains 'BEGIN SOLUTION'" in err
    assert "notebooks/01_behavior_cloning.ipynb: differs" in err
    assert "expected/01_behavior_cloning.json: expected data differ" in err


def test_one_nbgrader_run_releases_the_kits_notebooks_and_an_instructors_course_one_by_one(tmp_path, monkeypatch):
    calls: list[list[str]] = []

    def fake_nbgrader(args, course_dir, timeout=None):  # what nbgrader would write, without starting it
        calls.append(args)
        names = [p.name for p in (course_dir / "source").iterdir()] if args[1] == "*" else [args[1]]
        for name in names:
            (course_dir / "release" / name).mkdir(parents=True, exist_ok=True)

    monkeypatch.setattr(release, "run_nbgrader", fake_nbgrader)
    ours = ["01_behavior_cloning", "02_gaussian_mixtures"]
    course = tmp_path / "course"
    for name in ours:
        (course / "source" / name).mkdir(parents=True)
    out = release.generate_assignments(course, ours)
    assert calls == [["generate_assignment", "*", "--create", "--force"]]
    assert out == {name: course / "release" / name for name in ours}

    (course / "source" / "hw_of_my_own").mkdir()  # an instructor's course directory: theirs is not regenerated
    calls.clear()
    release.generate_assignments(course, ours)
    assert calls == [["generate_assignment", name, "--create", "--force"] for name in ours]
