"""Notebook 05 (covariate shift): the reference passes its checks, typical wrong answers are rejected
by the right check with a message that names the mistake, and the notebook's pieces behave."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from autograder import checks_05
from autograder.core import expected_for
from course_il.exercises import load
from wrong.build import ROOT, replace_cells
from wrong.corpus_05 import CORPUS, RIGHT, Wrong

NOTEBOOK = "05_covariate_shift"
SOLUTION = ROOT / "solutions" / f"{NOTEBOOK}.ipynb"
CHECKS = ("state_visitation", "expected_mistakes")


def _judge(check_name: str, fn, case: str) -> None:
    check = checks_05.CHECKS[check_name]
    data = check.probe(fn, hidden=case == "hidden")
    check.judge(data, expected_for(NOTEBOOK, check_name, case), case == "hidden")


def test_corpus_has_at_least_three_wrong_answers_per_exercise() -> None:
    for name in CHECKS:
        assert sum(w.check == name for w in CORPUS) >= 3, name
    assert len({w.name for w in CORPUS}) == len(CORPUS)


@pytest.mark.parametrize("case", ["visible", "hidden"])
def test_reference_passes_its_own_checks(case: str) -> None:
    ex = load(SOLUTION, list(CHECKS))
    for name in CHECKS:
        _judge(name, ex[name], case)


@pytest.mark.parametrize("case", ["visible", "hidden"])
@pytest.mark.parametrize("wrong", CORPUS, ids=lambda w: w.name)
def test_wrong_answer_is_rejected_by_its_check(wrong: Wrong, case: str, tmp_path: Path) -> None:
    nb = replace_cells(SOLUTION, tmp_path / f"{NOTEBOOK}.ipynb", {wrong.cell: wrong.source})
    ex = load(nb, list(CHECKS))
    with pytest.raises(AssertionError) as exc:
        _judge(wrong.check, ex[wrong.check], case)
    message = str(exc.value)
    assert wrong.says.lower() in message.lower(), message
    assert "expected:" in message and "hint:" in message
    other = next(c for c in CHECKS if c != wrong.check)
    _judge(other, ex[other], case)


@pytest.mark.parametrize("case", ["visible", "hidden"])
@pytest.mark.parametrize("name", list(RIGHT))
def test_correct_expected_mistakes_written_differently_passes(name: str, case: str, tmp_path: Path) -> None:
    ex = load(replace_cells(SOLUTION, tmp_path / f"{NOTEBOOK}.ipynb", {"expected_mistakes": RIGHT[name]}), list(CHECKS))
    _judge("expected_mistakes", ex.expected_mistakes, case)


@pytest.mark.parametrize("case", ["visible", "hidden"])
def test_the_slip_case_has_failures_on_the_experts_own_action(case: str) -> None:
    """Where the two readings of the fatal step disagree: episodes that slip into the lava on the expert's action."""
    ref = load(SOLUTION, ["expected_mistakes"])
    rec = checks_05.probe_expected_mistakes(ref.expected_mistakes, hidden=case == "hidden")["slips"]
    assert rec["slip"] > 0
    assert any(ep["failed"] and ep["matched"][-1] for ep in rec["episodes"])
    assert any(not ep["failed"] for ep in rec["episodes"])


def test_in_process_check_prints_what_passed(capfd) -> None:
    ref = load(SOLUTION, list(CHECKS))
    checks_05.check_state_visitation(ref.state_visitation)
    checks_05.check_expected_mistakes(ref.expected_mistakes, hidden=True)
    out = capfd.readouterr()
    assert "check_state_visitation: all visible checks passed" in out.out
    assert "check_expected_mistakes: all hidden checks passed" in out.out
    assert out.err == ""


def test_known_values_of_the_mistake_cases_hold_for_the_reference() -> None:
    ref = load(SOLUTION, ["expected_mistakes"])
    for case in ("visible", "hidden"):
        data = checks_05.probe_expected_mistakes(ref.expected_mistakes, hidden=case == "hidden")
        for name, rec in data.items():
            if rec["known"] is not None:
                assert rec["value"] == rec["known"], (case, name, rec)


def test_reference_visitation_sums_to_one_and_matches_a_hand_count() -> None:
    from course_il.envs.gridworld import GridWorldEnv
    from course_il.experts.gridworld import GridWorldExpert
    from course_il.rollout import rollout

    ref = load(SOLUTION, ["state_visitation"])
    env = GridWorldEnv("lava_corridor")
    traj = rollout(env, GridWorldExpert(env, "left"), seed=0)
    d = ref.state_visitation([traj], env.shape)
    assert d.shape == (5, 72) and abs(d.sum() - 1) < 1e-12
    np.testing.assert_allclose(d[1, 1:70], 1 / 69)  # 69 steps along the corridor row, the goal cell not counted
    assert d[1, 70] == 0 and d[2].sum() == 0
