"""Notebook 05 (covariate shift): the notebook's pieces behave, and the checks see what they judge. (The
reference passes its checks and typical wrong answers are rejected by the right check with a message that names
the mistake: ``tests/checks/test_wrong_answers.py``, over ``tests/wrong/corpus_05.py``.)"""

from __future__ import annotations

import numpy as np
import pytest

from autograder import checks_05
from course_il.exercises import load
from wrong.corpus_05 import SOLUTION

CHECKS = ("state_visitation", "expected_mistakes")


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
