"""``course-il grade``: the contract, scores, the sandbox, reports and exit codes."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import pytest

from autograder import contract
from course_il.commands import grade as grade_cmd
from course_il.exercises import exercise_cells
from course_il.grading import (ExerciseResult, GradingError, NotebookResult, format_result, grade_notebook,
                               gradescope_results, identify)
from wrong.build import RELEASE_01, ROOT, SOLUTION_01, replace_cells, solved_release

UNIT = ["01.mse_bc_loss", "01.fit"]  # the fast exercises (the integration check trains a policy)


def run_grade(argv: list[str]) -> int:
    parser = argparse.ArgumentParser()
    grade_cmd.add_arguments(parser)
    return grade_cmd.run(parser.parse_args(argv))


# ------------------------------------------------------------------ the contract


def test_contract_points_equal_the_notebook_test_cells() -> None:
    for stem, group in contract.NOTEBOOKS.items():
        cells = {c.grade_id: c for c in exercise_cells(ROOT / "solutions" / f"{stem}.ipynb") if c.kind == "test"}
        for ex in group:
            assert ex.grade_id in cells, f"{stem} has no test cell {ex.grade_id}"
            assert cells[ex.grade_id].points == pytest.approx(ex.points), ex.id
            # the test cell calls the check the contract names, with the functions it names
            assert f"check_{ex.check}(" in cells[ex.grade_id].source
            assert ex.checks.split(".")[-1] in cells[ex.grade_id].source
        assert {ex.grade_id for ex in group} == set(cells), "every autograded cell is in the contract"


def test_contract_functions_exist_in_solutions_and_release() -> None:
    from course_il.exercises import list_exercises

    for ex in contract.exercises():
        for path in (ROOT / "solutions" / f"{ex.notebook}.ipynb", ROOT / "notebooks" / f"{ex.notebook}.ipynb"):
            assert set(ex.functions) <= set(list_exercises(path)), (ex.id, path)
        check = ex.get_check()
        assert check.functions == ex.functions and set(check.cases) <= {"visible", "hidden"}


def test_list_prints_the_contract(capsys) -> None:
    assert run_grade(["--list"]) == 0
    out = capsys.readouterr().out
    assert "01.mse_bc_loss" in out and "01_behavior_cloning" in out and "mse_bc_loss + fit" in out
    row = next(line for line in out.splitlines() if line.startswith("01.fit"))
    assert row.split()[:4] == ["01.fit", "01_behavior_cloning", "fit", "4"]
    assert "10 points" in out


# ------------------------------------------------------------------ grading errors of the grader itself


def test_missing_file_exits_2(tmp_path: Path, capsys) -> None:
    assert run_grade([str(tmp_path / "nope.ipynb")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_not_a_notebook_exits_2(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "01_behavior_cloning.ipynb"
    bad.write_text("print('hello')")
    assert run_grade([str(bad)]) == 2
    assert "not a notebook" in capsys.readouterr().err


def test_unknown_assignment_exits_2(tmp_path: Path, capsys) -> None:
    other = tmp_path / "mine.ipynb"
    other.write_text(json.dumps({"cells": [], "metadata": {}, "nbformat": 4, "nbformat_minor": 5}))
    assert run_grade([str(other)]) == 2
    assert "cannot tell which assignment" in capsys.readouterr().err


def test_bad_options_exit_2(capsys) -> None:
    assert run_grade([]) == 2
    assert run_grade([str(RELEASE_01), "--timeout", "0"]) == 2
    assert run_grade([str(RELEASE_01), "--exercise", "01.nope"]) == 2
    assert "unknown exercise" in capsys.readouterr().err


def test_a_renamed_submission_is_identified_by_its_test_cells(tmp_path: Path) -> None:
    copy = tmp_path / "alice (1).ipynb"
    copy.write_bytes(RELEASE_01.read_bytes())
    assert identify(copy) == "01_behavior_cloning"
    with pytest.raises(GradingError):
        identify(tmp_path / "absent.ipynb")


# ------------------------------------------------------------------ scores


@pytest.mark.slow
def test_solution_scores_100_percent(capsys) -> None:
    assert run_grade([str(SOLUTION_01)]) == 0
    out = capsys.readouterr().out
    total = next(line for line in out.splitlines() if line.startswith("total"))
    assert total.split()[:4] == ["total", "10", "10", "100"]


@pytest.mark.slow
def test_stub_release_scores_0_with_not_implemented_per_exercise(tmp_path: Path, capsys) -> None:
    out_json = tmp_path / "results.json"
    assert run_grade([str(RELEASE_01), "--json", str(out_json)]) == 0
    out = capsys.readouterr().out
    for ex in contract.exercises("01_behavior_cloning"):
        row = next(line for line in out.splitlines() if line.startswith(ex.id))
        assert "error: NotImplementedError" in row and f" {ex.points:g}  " in row
    assert "0 %" in out
    results = json.loads(out_json.read_text())
    assert results["score"] == 0
    assert all("NotImplementedError" in t["output"] for t in results["tests"])


@pytest.mark.slow
def test_unit_exercises_of_solved_release_pass(tmp_path: Path) -> None:
    result = grade_notebook(solved_release(tmp_path / "01_behavior_cloning.ipynb"), exercise_ids=UNIT)
    assert [(r.exercise.id, r.status, r.score) for r in result.results] == [("01.mse_bc_loss", "passed", 3.0),
                                                                           ("01.fit", "passed", 4.0)]
    assert result.score == 7.0 and result.max_score == 7.0


@pytest.mark.slow
def test_syntax_error_scores_0_everywhere_with_the_load_error(tmp_path: Path) -> None:
    nb = replace_cells(SOLUTION_01, tmp_path / "01_behavior_cloning.ipynb",
                       {"fit": "def fit(policy, loss_fn, dataset, n_steps, batch_size=256, lr=1e-3, generator=None):\n"
                               "    for step in range(n_steps)\n        pass\n"})
    result = grade_notebook(nb, exercise_ids=UNIT)
    for r in result.results:
        assert r.score == 0 and r.status == "error"
        assert "SyntaxError" in r.summary and "grade_id 'fit'" in r.summary and "line 2" in r.summary
        assert "for step in range(n_steps)" in r.message
    assert "SyntaxError" in format_result(result)


# ------------------------------------------------------------------ the sandbox: student code cannot take the grader down


FIT_OK = "01.fit"


def _graded(tmp_path: Path, loss_source: str, timeout: float = 60.0) -> dict:
    nb = replace_cells(SOLUTION_01, tmp_path / "01_behavior_cloning.ipynb", {"mse_bc_loss": loss_source})
    result = grade_notebook(nb, timeout=timeout, exercise_ids=UNIT)
    by_id = {r.exercise.id: r for r in result.results}
    assert by_id[FIT_OK].status == "passed" and by_id[FIT_OK].score == 4  # the other exercise is unharmed
    assert by_id["01.mse_bc_loss"].score == 0
    return by_id["01.mse_bc_loss"]


SIG = "def mse_bc_loss(policy, obs, act):\n"


@pytest.mark.slow
def test_os_exit_is_a_crash_of_that_exercise(tmp_path: Path) -> None:
    r = _graded(tmp_path, "import os\n" + SIG + "    os._exit(1)\n")
    assert r.status == "crashed" and r.summary == "crashed (exit code 1)"


@pytest.mark.slow
def test_segfault_is_a_crash_of_that_exercise(tmp_path: Path) -> None:
    r = _graded(tmp_path, "import ctypes\n" + SIG + "    return ctypes.string_at(0)\n")
    assert r.status == "crashed" and r.summary == "crashed (signal SIGSEGV)"


@pytest.mark.slow
def test_sys_exit_is_an_error_of_that_exercise(tmp_path: Path) -> None:
    r = _graded(tmp_path, "import sys\n" + SIG + "    sys.exit(0)\n")
    assert r.status == "error" and "SystemExit" in r.summary and "sys.exit(0)" in r.message
    assert "cell 'mse_bc_loss' (#" in r.summary and "line 3" in r.summary


@pytest.mark.slow
def test_infinite_loop_times_out(tmp_path: Path) -> None:
    r = _graded(tmp_path, SIG + "    while True:\n        pass\n", timeout=6.0)
    assert r.status == "timeout" and r.summary == "timeout after 6s"
    assert r.seconds < 12


@pytest.mark.slow
def test_memory_blow_up_is_an_error_of_that_exercise(tmp_path: Path) -> None:
    r = _graded(tmp_path, SIG + "    hog = bytearray(64 * 1024 ** 3)\n    return hog\n")
    assert r.status in ("error", "crashed")
    assert "MemoryError" in r.summary or r.status == "crashed"
    if r.status == "error":
        assert "memory limit is" in r.message


@pytest.mark.slow
def test_exception_reports_the_students_line(tmp_path: Path) -> None:
    nb = replace_cells(SOLUTION_01, tmp_path / "01_behavior_cloning.ipynb",
                       {"mse_bc_loss": SIG + "    pred = policy(obs)\n    return pred.nonexistent()\n"})
    result = grade_notebook(nb, exercise_ids=["01.mse_bc_loss"])
    r = result.results[0]
    assert r.status == "error" and r.summary.startswith("error: AttributeError")
    assert "at cell 'mse_bc_loss' (#" in r.summary and "line 3" in r.summary
    assert "return pred.nonexistent()" in r.message


# ------------------------------------------------------------------ Gradescope


def test_gradescope_results_schema() -> None:
    group = contract.exercises("01_behavior_cloning")
    results = [ExerciseResult(group[0], 3.0, "passed", "passed"),
               ExerciseResult(group[1], 0.0, "failed", "failed: fit must return one loss per gradient step",
                              "visible checks: fit must return one loss per gradient step (n_steps=60)"),
               ExerciseResult(group[2], 0.0, "timeout", "timeout after 60s")]
    doc = gradescope_results([NotebookResult(Path("01_behavior_cloning.ipynb"), "01_behavior_cloning", results)])
    json.dumps(doc)  # serialisable
    assert doc["score"] == pytest.approx(3.0)
    assert [t["name"] for t in doc["tests"]] == ["01.mse_bc_loss (mse_bc_loss)", "01.fit (fit)",
                                                 "01.bc_integration (mse_bc_loss + fit)"]
    for test, ex in zip(doc["tests"], group):
        assert set(test) >= {"name", "score", "max_score", "output"}
        assert all(fn in test["name"] for fn in ex.functions)
        assert isinstance(test["score"], float) and test["max_score"] == float(ex.points)
    assert [t["score"] for t in doc["tests"]] == [3.0, 0.0, 0.0]
    assert "one loss per gradient step (n_steps=60)" in doc["tests"][1]["output"]
    assert doc["tests"][2]["output"] == "timeout after 60s"
    two = gradescope_results([NotebookResult(Path("a/01_behavior_cloning.ipynb"), "01_behavior_cloning", results[:1]),
                              NotebookResult(Path("b/x.ipynb"), "01_behavior_cloning", results[:1])])
    assert two["score"] == 6.0 and two["tests"][1]["name"].startswith("x.ipynb: ")


@pytest.mark.slow
def test_cli_json_and_exit_code_through_the_console_script(tmp_path: Path) -> None:
    out_json = tmp_path / "results.json"
    proc = subprocess.run([sys.executable, "-m", "course_il", "grade", str(RELEASE_01), "--exercise", "01.fit",
                           "--json", str(out_json)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(out_json.read_text())
    assert doc["score"] == 0 and doc["tests"][0]["max_score"] == 4.0


# ------------------------------------------------------------------ the pytest front end


@pytest.mark.slow
def test_pytest_autograder_front_end(tmp_path: Path) -> None:
    sub = solved_release(tmp_path / "01_behavior_cloning.ipynb")
    wrong = replace_cells(sub, tmp_path / "wrong" / "01_behavior_cloning.ipynb",
                          {"mse_bc_loss": SIG + "    return ((policy(obs) - act) ** 2).sum()\n"})
    proc = subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", str(ROOT / "autograder"),
                           "--submission", str(wrong), "-k", "mse_bc_loss or fit and not integration"],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)
    out = proc.stdout
    assert proc.returncode == 1, out  # a failing exercise is a failing test
    assert "points" in out and "summed over the batch" in out
    assert "01.mse_bc_loss" in out and "0 / 3" in out
    assert "01.fit" in out and "4 / 4" in out
