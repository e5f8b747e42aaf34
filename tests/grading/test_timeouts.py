"""Each exercise's own timeout: in the contract, applied by the runner, overridden by ``--timeout``, listed
by ``course-il grade --list`` and docs/exercises.md, and within an nbgrader test cell's time limit.

Nothing here trains: the runner's choice is seen through a stand-in for the child process, and the
timeouts that really run are a few seconds on an exercise whose function never returns.
"""

from __future__ import annotations

import argparse
import dataclasses
import re
from pathlib import Path

import pytest

from autograder import contract
from autograder.cli import main as course_il_main
from autograder.grading import DEFAULT_TIMEOUT, grade_notebook
from autograder.grading.runner import check_timeouts, timeout_for
from autograder.grading.sandbox import ProbeRun
from autograder.commands import grade as grade_cmd
from autograder.grading.options import parse_timeouts
from wrong.build import RELEASE_01, ROOT, replace_cells

NB01 = "01_behavior_cloning"
LOSS = "01.mse_bc_loss"


def run_grade(argv: list[str]) -> int:
    """``course-il grade ARGV``, in this process; its exit status."""
    return course_il_main(["grade", *argv])


@pytest.fixture
def own_timeouts(monkeypatch):
    """``own_timeouts({id: seconds})``: notebook 01's exercises with these timeouts of their own."""

    def install(seconds: dict[str, float]) -> None:
        group = tuple(dataclasses.replace(ex, timeout=seconds.get(ex.id, ex.timeout)) for ex in contract.NOTEBOOKS[NB01])
        monkeypatch.setitem(contract.NOTEBOOKS, NB01, group)

    return install


@pytest.fixture
def applied(monkeypatch) -> dict[str, float]:
    """The timeout ``run_isolated`` was given per exercise id; each exercise 'times out' at once."""
    from autograder.grading import runner

    seen: dict[str, float] = {}

    def run_isolated(spec):
        seen[spec.exercise_id] = spec.timeout
        return ProbeRun(status="timeout", seconds=0.0)

    monkeypatch.setattr(runner, "run_isolated", run_isolated)
    return seen


# ------------------------------------------------------------------ the contract


def test_every_exercise_has_a_timeout_generous_for_a_correct_solution() -> None:
    for ex in contract.exercises():
        assert ex.timeout >= DEFAULT_TIMEOUT, f"{ex.id}: no exercise gets less than the default"
        assert ex.timeout >= contract.TIMEOUT_FACTOR * ex.measured, (
            f"{ex.id}: {ex.timeout:g} s is less than {contract.TIMEOUT_FACTOR:g} x its measured {ex.measured:g} s")
    # the one that trains for half a minute has more than the default (it once timed out at 60 s, correct)
    assert contract.get("04.diffusion_integration").timeout > DEFAULT_TIMEOUT


def test_no_exercise_may_run_longer_than_an_nbgrader_test_cell() -> None:
    # nbgrader runs the same check in the kernel: a correct answer must get the same time on both front ends
    loader = pytest.importorskip("traitlets.config.loader")
    config = ROOT / "autograder" / "nbgrader_config.py"
    cfg = loader.PyFileConfigLoader(config.name, path=str(config.parent)).load_config()
    slowest = max(contract.exercises(), key=lambda ex: ex.timeout)
    assert slowest.timeout <= cfg.Execute.timeout, (
        f"{slowest.id} may take {slowest.timeout:g} s, an nbgrader test cell only {cfg.Execute.timeout} s: raise "
        "cell_timeout in autograder/nbgrader_config.py (and docs/instructors.md) or lower the exercise's timeout")


def test_list_and_the_docs_show_each_exercises_timeout(capsys) -> None:
    assert run_grade(["--list"]) == 0
    out = capsys.readouterr().out
    header, _, *rows = out.splitlines()
    assert header.split()[:6] == ["id", "notebook", "function", "points", "timeout", "(s)"]
    listed = {row.split()[0]: row for row in rows if row.split() and row.split()[0] in {e.id for e in contract.exercises()}}
    assert list(listed) == [ex.id for ex in contract.exercises()]
    for ex in contract.exercises():
        cells = listed[ex.id].split()
        assert cells[-2:] == [f"{ex.timeout:g}", ex.grade_id], listed[ex.id]
        assert cells[-3] == f"{ex.points:g}", listed[ex.id]

    text = (ROOT / "docs" / "exercises.md").read_text(encoding="utf-8")
    table = re.findall(r"^\| `(\d\d\.\w+)` \| `(\w+)` \| (.+?) \| (\S+) \| (\S+) \| `(\w+)` \|$", text, re.M)
    assert [row[0] for row in table] == [ex.id for ex in contract.exercises()], "docs/exercises.md's table"
    for (ex_id, notebook, functions, points, timeout, cell), ex in zip(table, contract.exercises()):
        assert (notebook, functions, points, timeout, cell) == (
            ex.notebook, " + ".join(f"`{f}`" for f in ex.functions), f"{ex.points:g}", f"{ex.timeout:g}", ex.grade_id)


# ------------------------------------------------------------------ the runner's choice (no child process)


def test_timeout_for_an_exercise_is_its_own_unless_overridden() -> None:
    ex = contract.get("04.diffusion_integration")
    assert timeout_for(ex) == ex.timeout
    assert timeout_for(ex, 7) == 7.0
    assert timeout_for(ex, {"04.diffusion_integration": 300}) == 300.0
    assert timeout_for(ex, {"04.q_sample": 5}) == ex.timeout
    for bad in (0, -1, float("nan"), {"04.q_sample": 0}, {"99.nope": 5}, True):
        with pytest.raises(ValueError):
            check_timeouts(bad)


def test_the_runner_applies_each_exercises_own_timeout(own_timeouts, applied) -> None:
    own_timeouts({"01.bc_integration": 90.0})
    result = grade_notebook(RELEASE_01)
    assert applied == {"01.mse_bc_loss": 60.0, "01.fit": 60.0, "01.bc_integration": 90.0}
    by_id = {r.exercise.id: r for r in result.results}
    assert by_id["01.bc_integration"].summary == "timeout after 90s"
    assert "did not finish within 90 s" in by_id["01.bc_integration"].message
    assert by_id["01.fit"].summary == "timeout after 60s"


def test_a_timeout_overrides_every_exercises_own_or_one(own_timeouts, applied) -> None:
    own_timeouts({"01.bc_integration": 90.0})
    result = grade_notebook(RELEASE_01, timeout=5)
    assert applied == {"01.mse_bc_loss": 5.0, "01.fit": 5.0, "01.bc_integration": 5.0}
    assert {r.summary for r in result.results} == {"timeout after 5s"}
    assert all("did not finish within 5 s" in r.message for r in result.results)
    grade_notebook(RELEASE_01, timeout={"01.fit": 7})
    assert applied == {"01.mse_bc_loss": 60.0, "01.fit": 7.0, "01.bc_integration": 90.0}


def test_course_il_grade_timeout_options(own_timeouts, applied, capsys) -> None:
    own_timeouts({"01.bc_integration": 90.0})
    assert run_grade([str(RELEASE_01)]) == 0
    assert applied == {"01.mse_bc_loss": 60.0, "01.fit": 60.0, "01.bc_integration": 90.0}
    assert "timeout after 90s" in capsys.readouterr().out
    assert run_grade([str(RELEASE_01), "--timeout", "4"]) == 0
    assert set(applied.values()) == {4.0}
    assert run_grade([str(RELEASE_01), "--timeout", "01.fit=8", "--timeout", "3"]) == 0
    assert applied == {"01.mse_bc_loss": 3.0, "01.fit": 8.0, "01.bc_integration": 3.0}
    assert run_grade([str(RELEASE_01), "--timeout", "01.fit=8"]) == 0
    assert applied == {"01.mse_bc_loss": 60.0, "01.fit": 8.0, "01.bc_integration": 90.0}
    capsys.readouterr()
    for bad, says in (("0", "must be > 0"), ("soon", "give seconds"), ("01.nope=5", "unknown exercise 01.nope"),
                      ("01.fit=-2", "must be > 0")):
        assert run_grade([str(RELEASE_01), "--timeout", bad]) == 2, bad
        assert says in capsys.readouterr().err, bad


def test_parse_timeouts() -> None:
    assert parse_timeouts(None) is None
    assert parse_timeouts(["45"]) == 45.0
    assert parse_timeouts(["04.diffusion_integration=300"]) == {"04.diffusion_integration": 300.0}
    both = parse_timeouts(["30", "04.diffusion_integration=300"])
    assert both["04.diffusion_integration"] == 300.0 and both["01.fit"] == 30.0
    assert set(both) == {ex.id for ex in contract.exercises()}


def test_the_help_and_the_guides_say_which_exercises_get_longer(capsys) -> None:
    parser = argparse.ArgumentParser(description=grade_cmd.DESCRIPTION)
    grade_cmd.add_arguments(parser)
    text = " ".join(parser.format_help().split())
    assert "S overrides every exercise's own time limit" in text and "ID=S" in text and "--list" in text
    assert f"{DEFAULT_TIMEOUT:g} s for most" in text
    docs = {name: " ".join((ROOT / "docs" / name).read_text(encoding="utf-8").split())
            for name in ("exercises.md", "instructors.md")}
    for ex in contract.exercises():
        if ex.timeout != DEFAULT_TIMEOUT:  # named with its timeout in the help and both guides
            assert f"{ex.timeout:g} s for {ex.id}" in text, ex.id
            for name, doc in docs.items():
                assert f"{ex.timeout:g} s for `{ex.id}`" in doc, (name, ex.id)


# ------------------------------------------------------------------ in a real child: an exercise that never returns


def test_a_hung_exercise_stops_at_its_own_timeout_or_the_one_given(tmp_path: Path, own_timeouts, capsys) -> None:
    nb = replace_cells(RELEASE_01, tmp_path / f"{NB01}.ipynb",
                       {"mse_bc_loss": "import time\ndef mse_bc_loss(policy, obs, act):\n    while True:\n"
                                       "        time.sleep(0.05)\n"})
    own_timeouts({LOSS: 2.0})
    r = grade_notebook(nb, exercise_ids=[LOSS]).results[0]
    assert (r.status, r.summary, r.score) == ("timeout", "timeout after 2s", 0.0)
    assert "did not finish within 2 s" in r.message
    r = grade_notebook(nb, timeout=3, exercise_ids=[LOSS]).results[0]
    assert (r.status, r.summary) == ("timeout", "timeout after 3s")
    assert run_grade([str(nb), "--exercise", LOSS, "--timeout", f"{LOSS}=2.5"]) == 0
    assert "timeout after 2.5s" in capsys.readouterr().out
