"""``course-il grade``: the contract, scores, the sandbox, reports and exit codes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from autograder import contract
from autograder.cli import main as course_il_main
from autograder.commands import grade as grade_cmd
from course_il.exercises import exercise_cells
from autograder.grading import (GRADER_ERROR, ExerciseResult, GradingError, NotebookResult, StaleExpectedError,
                               format_result, grade_notebook, gradescope_results, identify, results_file_names,
                               ungradable)
from wrong.build import RELEASE_01, ROOT, SOLUTION_01, replace_cells, solved_release

UNIT = ["01.mse_bc_loss", "01.fit"]  # the fast exercises (the integration check trains a policy)


def run_grade(argv: list[str]) -> int:
    """``course-il grade ARGV``, in this process; its exit status."""
    return course_il_main(["grade", *argv])


# ------------------------------------------------------------------ the contract


@pytest.mark.requires_solutions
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


@pytest.mark.requires_solutions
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
    assert row.split()[:5] == ["01.fit", "01_behavior_cloning", "fit", "4", "60"]  # points, then the timeout
    assert "timeout (s)" in out.splitlines()[0]
    assert "10 points" in out


# ------------------------------------------------------------------ grading errors of the grader itself


def test_missing_file_exits_2_and_says_so_once_on_stderr(tmp_path: Path, capsys) -> None:
    assert run_grade([str(tmp_path / "nope.ipynb")]) == 2
    out, err = capsys.readouterr()
    assert err.count("does not exist") == 1 and "does not exist" not in out


def test_a_missing_path_says_the_command_that_works_from_here(tmp_path: Path, monkeypatch, capsys) -> None:
    (tmp_path / "notebooks").mkdir()
    (tmp_path / "notebooks" / "01_behavior_cloning.ipynb").write_bytes(RELEASE_01.read_bytes())
    monkeypatch.chdir(tmp_path)
    assert run_grade(["01_behavior_cloning.ipynb"]) == 2
    assert "(from this folder: course-il grade notebooks/01_behavior_cloning.ipynb)" in capsys.readouterr().err


@pytest.mark.slow
def test_the_notebooks_own_command_works_from_inside_notebooks(tmp_path: Path, monkeypatch, capsys) -> None:
    # the notebook says `course-il grade notebooks/01_behavior_cloning.ipynb`; a Jupyter terminal opens in notebooks/
    (tmp_path / "notebooks").mkdir()
    (tmp_path / "notebooks" / "01_behavior_cloning.ipynb").write_bytes(RELEASE_01.read_bytes())
    monkeypatch.chdir(tmp_path / "notebooks")
    assert run_grade(["notebooks/01_behavior_cloning.ipynb", "--exercise", "01.fit"]) == 0
    out = capsys.readouterr().out
    assert "note: you are in notebooks/ already: grading 01_behavior_cloning.ipynb" in out
    assert "01.fit" in out and "not implemented yet" in out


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


@pytest.mark.requires_solutions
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
        assert "not done: " in row and "not implemented yet" in row and f" {ex.points:g}  " in row
    assert "0 %" in out
    results = json.loads(out_json.read_text())
    assert results["score"] == 0
    assert all("is not implemented yet" in t["output"] or "are not implemented yet" in t["output"]
               for t in results["tests"])


@pytest.mark.requires_solutions
@pytest.mark.slow
def test_unit_exercises_of_solved_release_pass(tmp_path: Path) -> None:
    result = grade_notebook(solved_release(tmp_path / "01_behavior_cloning.ipynb"), exercise_ids=UNIT)
    assert [(r.exercise.id, r.status, r.score) for r in result.results] == [("01.mse_bc_loss", "passed", 3.0),
                                                                           ("01.fit", "passed", 4.0)]
    assert result.score == 7.0 and result.max_score == 7.0


@pytest.mark.requires_solutions
@pytest.mark.slow
def test_a_syntax_error_costs_only_the_exercises_of_its_cell(tmp_path: Path) -> None:
    nb = replace_cells(SOLUTION_01, tmp_path / "01_behavior_cloning.ipynb",
                       {"fit": "def fit(policy, loss_fn, dataset, n_steps, batch_size=256, lr=1e-3, generator=None):\n"
                               "    for step in range(n_steps)\n        pass\n"})
    result = grade_notebook(nb, exercise_ids=UNIT)
    loss, fit = result.results
    assert (loss.status, loss.score) == ("passed", 3.0)  # its own cell is fine
    assert fit.score == 0 and fit.status == "error"
    assert "SyntaxError in cell 'fit' (cell 9 of the notebook), line 2" in fit.summary
    assert "for step in range(n_steps)" in fit.message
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


def _loss_alone(tmp_path: Path, loss_source: str, **options):
    """The loss exercise graded alone (``grade_notebook``'s ``options``) in a copy of the solution whose loss cell
    is ``loss_source``: its result."""
    nb = replace_cells(SOLUTION_01, tmp_path / "01_behavior_cloning.ipynb", {"mse_bc_loss": loss_source})
    return grade_notebook(nb, exercise_ids=["01.mse_bc_loss"], **options).results[0]


SIG = "def mse_bc_loss(policy, obs, act):\n"


@pytest.mark.requires_solutions
@pytest.mark.slow
def test_os_exit_is_a_crash_of_that_exercise(tmp_path: Path) -> None:
    r = _graded(tmp_path, "import os\n" + SIG + "    os._exit(1)\n")
    assert r.status == "crashed" and r.summary == "crashed (exit code 1)"


@pytest.mark.requires_solutions
@pytest.mark.slow
def test_segfault_is_a_crash_of_that_exercise(tmp_path: Path) -> None:
    r = _graded(tmp_path, "import ctypes\n" + SIG + "    return ctypes.string_at(0)\n")
    assert r.status == "crashed" and r.summary == "crashed (signal SIGSEGV)"


@pytest.mark.requires_solutions
@pytest.mark.slow
def test_sys_exit_is_an_error_of_that_exercise(tmp_path: Path) -> None:
    r = _graded(tmp_path, "import sys\n" + SIG + "    sys.exit(0)\n")
    assert r.status == "error" and "SystemExit" in r.summary and "sys.exit(0)" in r.message
    assert "at cell 'mse_bc_loss', line 3" in r.summary


@pytest.mark.requires_solutions
@pytest.mark.slow
def test_infinite_loop_times_out(tmp_path: Path) -> None:
    # the timeout is per exercise: only the looping one is graded with a short one
    r = _loss_alone(tmp_path, SIG + "    while True:\n        pass\n", timeout=6.0)
    assert r.status == "timeout" and r.summary == "timeout after 6s" and r.score == 0
    assert r.seconds < 12


@pytest.mark.requires_solutions
@pytest.mark.slow
def test_memory_blow_up_is_an_error_of_that_exercise(tmp_path: Path) -> None:
    r = _graded(tmp_path, SIG + "    hog = bytearray(64 * 1024 ** 3)\n    return hog\n")
    assert r.status in ("error", "crashed")
    assert "MemoryError" in r.summary or r.status == "crashed"
    if r.status == "error":
        assert "memory limit is" in r.message


@pytest.mark.requires_solutions
@pytest.mark.slow
def test_exception_reports_the_students_line(tmp_path: Path) -> None:
    r = _loss_alone(tmp_path, SIG + "    pred = policy(obs)\n    return pred.nonexistent()\n")
    assert r.status == "error" and r.summary.startswith("error: AttributeError")
    assert "at cell 'mse_bc_loss', line 3" in r.summary
    assert "in cell 'mse_bc_loss' (cell 6 of the notebook), line 3: `return pred.nonexistent()`" in r.message


# ------------------------------------------------------------------ Gradescope


def test_gradescope_results_schema() -> None:
    group = contract.exercises("01_behavior_cloning")
    results = [ExerciseResult(group[0], 3.0, "passed", "passed"),
               ExerciseResult(group[1], 0.0, "failed", "failed: fit must return one loss per gradient step",
                              "visible checks: fit must return one loss per gradient step (n_steps=60)"),
               ExerciseResult(group[2], 0.0, "timeout", "timeout after 60s")]
    doc = gradescope_results(NotebookResult(Path("01_behavior_cloning.ipynb"), "01_behavior_cloning", results))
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
    assert doc["output"] == "01_behavior_cloning.ipynb: 3 / 10 points"


def test_gradescope_results_of_a_file_that_could_not_be_graded() -> None:
    doc = gradescope_results(ungradable(Path("up/01_behavior_cloning.ipynb"), "up/01_behavior_cloning.ipynb is not a notebook"))
    assert doc["score"] == 0 and "could not be graded: up/01_behavior_cloning.ipynb is not a notebook" in doc["output"]
    assert [(t["score"], t["max_score"]) for t in doc["tests"]] == [(0.0, 3.0), (0.0, 4.0), (0.0, 3.0)]
    unknown = gradescope_results(ungradable(Path("notes.txt"), "cannot tell which assignment notes.txt is"))
    assert unknown["score"] == 0 and unknown["tests"] == [] and "cannot tell" in unknown["output"]


def test_results_file_names_follow_the_submission_paths(tmp_path: Path) -> None:
    paths = [tmp_path / "submissions" / name / "01_behavior_cloning.ipynb" for name in ("alice", "bob")]
    names = results_file_names(paths)
    assert list(names.values()) == ["alice__01_behavior_cloning.json", "bob__01_behavior_cloning.json"]
    deeper = results_file_names([tmp_path / "s" / "a" / "x" / "01.ipynb", tmp_path / "s" / "b" / "01.ipynb"])
    assert list(deeper.values()) == ["a__x__01.json", "b__01.json"]
    assert list(results_file_names([tmp_path / "one" / "01_behavior_cloning.ipynb"]).values()) == ["01_behavior_cloning.json"]
    with pytest.raises(ValueError, match="would both be written to a__b.json"):
        results_file_names([tmp_path / "a__b.ipynb", tmp_path / "a" / "b.ipynb"])


# ------------------------------------------------------------------ several files, and who is at fault (no child process)


def _not_implemented(exercise_id: str, case: str) -> dict:
    return {"status": "error", "exception": "NotImplementedError", "message": "exercise: not done yet", "memory": False,
            "hint": None, "student_line": "cell 'fit', line 30", "student_cell": None, "traceback": ""}


@pytest.fixture
def fake_probes(monkeypatch):
    """Replace the child process by canned probe data: ``fake_probes(fn)`` with ``fn(exercise_id, case) -> record``."""
    from autograder.grading import runner
    from autograder.grading.sandbox import ProbeRun

    calls: list[str] = []

    def install(record=_not_implemented):
        def run_isolated(spec):
            calls.append(spec.exercise_id)
            return ProbeRun(status="ok", cases={case: record(spec.exercise_id, case) for case in spec.cases})
        monkeypatch.setattr(runner, "run_isolated", run_isolated)
        return calls

    return install


def test_a_file_that_cannot_be_graded_does_not_stop_the_others(tmp_path: Path, fake_probes, capsys) -> None:
    fake_probes()
    subs = tmp_path / "submissions"
    alice = subs / "alice" / "01_behavior_cloning.ipynb"
    alice.parent.mkdir(parents=True)
    alice.write_bytes(RELEASE_01.read_bytes())
    bob = subs / "bob" / "01_behavior_cloning.ipynb"  # never uploaded
    carol = subs / "carol" / "01_behavior_cloning.ipynb"
    carol.parent.mkdir()
    carol.write_text("print('not a notebook')")
    out_dir = tmp_path / "results"
    assert run_grade([str(bob), str(alice), str(carol), "--json-dir", str(out_dir)]) == 0  # alice was graded
    out, err = capsys.readouterr()
    assert "bob/01_behavior_cloning.ipynb: notebook" in err and "does not exist" in err
    assert "could not be graded" in out and "3 notebooks: 0 / 30 points; 2 could not be graded (0 points)" in out
    files = sorted(p.name for p in out_dir.iterdir())
    assert files == ["alice__01_behavior_cloning.json", "bob__01_behavior_cloning.json", "carol__01_behavior_cloning.json"]
    bob_doc = json.loads((out_dir / "bob__01_behavior_cloning.json").read_text())
    assert bob_doc["score"] == 0 and "does not exist" in bob_doc["output"]
    assert sum(t["max_score"] for t in bob_doc["tests"]) == 10.0
    alice_doc = json.loads((out_dir / "alice__01_behavior_cloning.json").read_text())
    assert [t["name"] for t in alice_doc["tests"]][0] == "01.mse_bc_loss (mse_bc_loss)"  # no file name prefix
    assert "NotImplementedError" in alice_doc["tests"][0]["output"]


def test_exit_2_when_no_file_could_be_graded(tmp_path: Path, fake_probes, capsys) -> None:
    calls = fake_probes()
    bad = tmp_path / "b" / "01_behavior_cloning.ipynb"
    bad.parent.mkdir()
    bad.write_text("{}")
    out_dir = tmp_path / "results"
    assert run_grade([str(tmp_path / "a" / "01_behavior_cloning.ipynb"), str(bad), "--json-dir", str(out_dir)]) == 2
    assert "no file could be graded" in capsys.readouterr().err and calls == []
    assert [json.loads(p.read_text())["score"] for p in sorted(out_dir.iterdir())] == [0, 0]  # still written


@pytest.mark.requires_solutions
def test_json_is_for_one_submission(tmp_path: Path, capsys) -> None:
    assert run_grade([str(RELEASE_01), str(SOLUTION_01), "--json", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err
    assert "--json writes the results.json of one submission" in err and "use --json-dir DIR" in err
    assert run_grade([str(RELEASE_01), "--json", "r.json", "--json-dir", str(tmp_path)]) == 2
    assert "not both" in capsys.readouterr().err
    assert not (tmp_path / "r.json").exists()


def _stale_expected(tmp_path: Path, monkeypatch, edit) -> Path:
    import autograder.core

    data = json.loads((autograder.core.EXPECTED_DIR / "01_behavior_cloning.json").read_text())
    edit(data["checks"])
    stale = tmp_path / "expected"
    stale.mkdir()
    (stale / "01_behavior_cloning.json").write_text(json.dumps(data))
    monkeypatch.setattr(autograder.core, "EXPECTED_DIR", stale)
    return stale / "01_behavior_cloning.json"


def test_stale_expected_data_stop_the_grader_before_any_student_code(tmp_path: Path, monkeypatch, fake_probes,
                                                                    capsys) -> None:
    calls = fake_probes()
    path = _stale_expected(tmp_path, monkeypatch, lambda checks: checks["fit"].pop("hidden"))
    with pytest.raises(StaleExpectedError, match=r"no expected data for check 'fit', case 'hidden'.*course-il assign"):
        grade_notebook(RELEASE_01)
    assert run_grade([str(RELEASE_01), "--json", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "run `course-il assign`" in err
    assert calls == [] and not (tmp_path / "r.json").exists()  # no verdict is better than a wrong one


def _probe_data(source: str | None = None) -> dict:
    """Probe data of ``mse_bc_loss`` (the solution's, or ``source`` pasted into the solutions notebook), in-process."""
    import torch

    from autograder import checks_01
    from course_il.exercises import load

    nb = SOLUTION_01 if source is None else replace_cells(SOLUTION_01, Path(source[1]), {"mse_bc_loss": source[0]})
    fn = load(nb, ["mse_bc_loss"]).mse_bc_loss
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return {case: checks_01.probe_mse_bc_loss(fn, hidden=case == "hidden") for case in ("visible", "hidden")}
    finally:
        torch.set_num_threads(threads)


@pytest.mark.requires_solutions
def test_expected_data_without_a_part_are_that_exercises_rejection(tmp_path: Path, monkeypatch, fake_probes) -> None:
    # a part the child wrote and the stored data lack: stale data or forged ones look the same here, so the
    # exercise is charged (never the whole grading) and the message tells the instructor what to run
    data = _probe_data()
    fake_probes(lambda ex, case: {"status": "ok", "data": data[case]})
    _stale_expected(tmp_path, monkeypatch, lambda checks: checks["mse_bc_loss"]["visible"].pop("one_action_dim"))
    r = grade_notebook(RELEASE_01, exercise_ids=["01.mse_bc_loss"]).results[0]
    assert (r.status, r.score) == ("rejected", 0.0)
    assert r.summary == "rejected: keys the probe never writes: 'one_action_dim'"
    assert "run `course-il assign`" in r.message


@pytest.mark.requires_solutions
def test_judge_crash_is_a_grader_error_and_an_assertion_a_failure(tmp_path: Path, fake_probes, capsys) -> None:
    good = _probe_data()
    wrong = _probe_data(("import torch\n" + SIG + "    return ((policy(obs) - act) ** 2).sum()\n",
                         str(tmp_path / "w.ipynb")))
    broken = {case: {**d, "main": {}} for case, d in good.items()}  # the probe's keys, but not its data
    for data, status in ((good, "passed"), (wrong, "failed"), (broken, GRADER_ERROR)):
        fake_probes(lambda ex, case, data=data: {"status": "ok", "data": data[case]})
        r = grade_notebook(RELEASE_01, exercise_ids=["01.mse_bc_loss"]).results[0]
        assert (r.status, r.score) == (status, 3.0 if status == "passed" else 0.0), r.message
    assert r.summary == "grader error: KeyError in the judge of mse_bc_loss"
    assert "a bug in the grader, not a verdict on your code" in r.message and "Traceback" in r.message
    out_json = tmp_path / "r.json"
    assert run_grade([str(RELEASE_01), "--exercise", "01.mse_bc_loss", "--json", str(out_json)]) == 3
    out, err = capsys.readouterr()
    assert "grader error" in out and "the grader failed while judging 1 exercise(s)" in err
    assert json.loads(out_json.read_text())["score"] == 0  # the results are still written


@pytest.mark.requires_solutions
def test_name_error_record_says_the_other_cells_do_not_run(tmp_path: Path) -> None:
    from course_il.exercises import NAME_ERROR_HINT, load
    from autograder.grading.child import _error_record
    from autograder.grading.runner import _verdict
    from autograder.grading.sandbox import ProbeRun

    nb = replace_cells(SOLUTION_01, tmp_path / "01_behavior_cloning.ipynb",
                       {"mse_bc_loss": SIG + "    return squared_error(policy(obs), act)\n"})
    fn = load(nb, ["mse_bc_loss"]).mse_bc_loss
    with pytest.raises(NameError) as exc:
        fn(None, None, None)
    rec = _error_record(exc.value, nb)
    assert rec["hint"] == NAME_ERROR_HINT and "student_source" not in rec
    assert rec["student_line"] == "cell 'mse_bc_loss', line 2"
    r = _verdict(contract.get("01.mse_bc_loss"), ProbeRun(status="ok", cases={"visible": rec}), 60.0, None)
    assert r.status == "error" and r.summary == ("error: NameError: name 'squared_error' is not defined "
                                                 "at cell 'mse_bc_loss', line 2")
    assert f"hint: {NAME_ERROR_HINT}" in r.message


def test_pytest_front_end_limits_match_the_cli() -> None:
    from autograder.conftest import grading_limits
    from autograder.grading import DEFAULT_MEMORY_MB

    # no --grade-timeout: each exercise's own timeout, as course-il grade without --timeout
    assert grading_limits(None, DEFAULT_MEMORY_MB) == {"timeout": None, "memory_mb": DEFAULT_MEMORY_MB}
    assert grading_limits(None, 0) == {"timeout": None, "memory_mb": None}  # 0: no limit, as --memory-mb 0
    assert grading_limits(["5"], 512) == {"timeout": 5.0, "memory_mb": 512}
    assert grading_limits(["01.fit=7"], 512)["timeout"]["01.fit"] == 7.0  # ID=S, as course-il grade --timeout
    with pytest.raises(pytest.UsageError, match="--grade-timeout must be > 0"):
        grading_limits(["0"], DEFAULT_MEMORY_MB)
    with pytest.raises(pytest.UsageError, match="--grade-memory-mb must be >= 0"):
        grading_limits(None, -1)


@pytest.mark.requires_solutions
@pytest.mark.slow
def test_json_dir_writes_one_results_file_per_submission(tmp_path: Path, capsys) -> None:
    alice = solved_release(tmp_path / "submissions" / "alice" / "01_behavior_cloning.ipynb")
    bob = tmp_path / "submissions" / "bob" / "01_behavior_cloning.ipynb"
    bob.parent.mkdir()
    bob.write_bytes(RELEASE_01.read_bytes())
    out_dir = tmp_path / "results"
    assert run_grade([str(alice), str(bob), "--exercise", "01.mse_bc_loss", "--json-dir", str(out_dir)]) == 0
    docs = {p.name: json.loads(p.read_text()) for p in out_dir.iterdir()}
    assert {name: doc["score"] for name, doc in docs.items()} == {"alice__01_behavior_cloning.json": 3.0,
                                                                  "bob__01_behavior_cloning.json": 0.0}
    assert "wrote 2 results files" in capsys.readouterr().out


@pytest.mark.slow
def test_cli_json_and_exit_code_through_the_console_script(tmp_path: Path) -> None:
    out_json = tmp_path / "results.json"
    proc = subprocess.run([sys.executable, "-m", "autograder.cli", "grade", str(RELEASE_01), "--exercise", "01.fit",
                           "--json", str(out_json)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(out_json.read_text())
    assert doc["score"] == 0 and doc["tests"][0]["max_score"] == 4.0


# ------------------------------------------------------------------ the pytest front end


@pytest.mark.requires_solutions
@pytest.mark.slow
def test_pytest_autograder_front_end(tmp_path: Path) -> None:
    sub = solved_release(tmp_path / "01_behavior_cloning.ipynb")
    wrong = replace_cells(sub, tmp_path / "wrong" / "01_behavior_cloning.ipynb",
                          {"mse_bc_loss": SIG + "    return ((policy(obs) - act) ** 2).sum()\n"})
    # from the student's folder, as with an installed kit: no checkout around, a relative path
    proc = subprocess.run([sys.executable, "-m", "autograder", "--submission", "wrong/01_behavior_cloning.ipynb",
                           "-k", "mse_bc_loss or fit and not integration"],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    out = proc.stdout
    assert proc.returncode == 1, out + proc.stderr  # a failing exercise is a failing test
    assert "points" in out and "summed over the batch" in out
    rows = {line.split()[0]: line.split()[1:3] for line in out.splitlines() if line.strip().startswith("01.")}
    assert rows == {"01.mse_bc_loss": ["3", "0"], "01.fit": ["4", "4"]}
    assert "cache" not in " ".join(p.name for p in (ROOT / "autograder").iterdir())


def test_pytest_front_end_without_a_submission_says_how(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "autograder"], capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert proc.returncode == 2 and "--submission" in proc.stderr


# ------------------------------------------------------------------ one copy of each thing, arrows one way


def test_the_library_does_not_import_the_grader() -> None:
    """The checks and the grading machinery use the library; the library (all of course_il but its CLI
    commands, which call the grader) never imports ``autograder``."""
    import ast

    offenders = []
    for path in sorted((ROOT / "course_il").rglob("*.py")):
        if "commands" in path.relative_to(ROOT / "course_il").parts:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            offenders += [f"{path.relative_to(ROOT)}:{node.lineno}" for n in names if n.split(".")[0] == "autograder"]
    assert offenders == []
    assert not (ROOT / "course_il" / "grading").exists()


def test_one_table_formatter() -> None:
    import inspect

    from autograder.grading import report

    assert not hasattr(contract, "format_table")
    assert "format_table" in inspect.getsource(report.format_result)
    assert "format_table" in inspect.getsource(grade_cmd.contract_table)
