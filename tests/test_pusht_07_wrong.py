"""Notebook 07's grader can fail: every typical wrong answer is rejected by the check meant for it,
and correct answers written another way pass.

The corpus (``tests/wrong/corpus_07.py``) edits one mistake into one reference cell of
``solutions/07_pusht.ipynb``. The check for that exercise must fail with a message that
names the mistake (its ``says``), with expected/got/hint lines; the reference and the
alternative answers pass every check, visible and hidden.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from autograder import checks_07
from autograder.core import expected_for
from course_il.exercises import load
from wrong.build import replace_cells
from wrong.corpus_07 import CORPUS, RIGHT, SOLUTION_07, Wrong

pytestmark = pytest.mark.requires_solutions("07_pusht")
NOTEBOOK = "07_pusht"
UNIT_CHECKS = ("chunk_demos", "receding_horizon_step")


def _judge(check_name: str, fn, case: str) -> None:
    check = checks_07.CHECKS[check_name]
    data = check.probe(fn, hidden=case == "hidden")
    check.judge(data, expected_for(NOTEBOOK, check_name, case), case == "hidden")


def test_corpus_has_at_least_five_wrong_answers_per_exercise() -> None:
    for name in UNIT_CHECKS:
        assert sum(w.check == name for w in CORPUS) >= 5, name
    assert len({(w.check, w.name) for w in CORPUS}) == len(CORPUS)


@pytest.mark.parametrize("case", ["visible", "hidden"])
def test_reference_passes_its_own_checks(case: str) -> None:
    ex = load(SOLUTION_07, list(UNIT_CHECKS))
    for name in UNIT_CHECKS:
        _judge(name, ex[name], case)


@pytest.mark.parametrize("case", ["visible", "hidden"])
@pytest.mark.parametrize("wrong", CORPUS, ids=lambda w: f"{w.check}-{w.name}")
def test_wrong_answer_is_rejected_by_its_check(wrong: Wrong, case: str, tmp_path: Path) -> None:
    nb = replace_cells(SOLUTION_07, tmp_path / f"{NOTEBOOK}.ipynb", {wrong.cell: wrong.source})
    ex = load(nb, list(UNIT_CHECKS))
    with pytest.raises(AssertionError) as exc:
        _judge(wrong.check, ex[wrong.check], case)
    message = str(exc.value)
    assert wrong.says.lower() in message.lower(), message
    assert "expected:" in message and "hint:" in message, message


@pytest.mark.parametrize("case", ["visible", "hidden"])
@pytest.mark.parametrize("name", list(RIGHT))
def test_correct_answers_written_differently_pass(name: str, case: str, tmp_path: Path) -> None:
    cells = RIGHT[name]
    ex = load(replace_cells(SOLUTION_07, tmp_path / f"{name}.ipynb", cells), list(UNIT_CHECKS))
    for check in cells:
        _judge(check, ex[check], case)


def test_the_integration_check_replays_the_expert_and_rejects_a_late_chunk(tmp_path: Path) -> None:
    ex = load(SOLUTION_07, list(UNIT_CHECKS))
    data = checks_07.probe_chunk_integration(ex.chunk_demos, ex.receding_horizon_step)
    checks_07.judge_chunk_integration(data, None)
    assert data["replay_max_coverage"] == data["demo_max_coverage"]  # deterministic: an exact replay
    late = next(w for w in CORPUS if w.name == "chunk_off_by_one")
    bad = load(replace_cells(SOLUTION_07, tmp_path / "late.ipynb", {late.cell: late.source}), list(UNIT_CHECKS))
    data = checks_07.probe_chunk_integration(bad.chunk_demos, ex.receding_horizon_step)
    with pytest.raises(AssertionError, match="drift off"):
        checks_07.judge_chunk_integration(data, None)


def test_in_process_checks_are_the_notebook_front_end(capfd) -> None:
    ex = load(SOLUTION_07, list(UNIT_CHECKS))
    checks_07.check_chunk_demos(ex.chunk_demos, hidden=True)
    checks_07.check_receding_horizon_step(ex.receding_horizon_step)
    out = capfd.readouterr()
    assert "check_chunk_demos: all hidden checks passed" in out.out
    assert "check_receding_horizon_step: all visible checks passed" in out.out
    assert out.err == ""


def test_checks_leave_the_callers_random_state_alone() -> None:
    ex = load(SOLUTION_07, list(UNIT_CHECKS))
    torch.manual_seed(123)
    expected = torch.rand(3)
    torch.manual_seed(123)
    checks_07.check_chunk_demos(ex.chunk_demos)
    checks_07.check_receding_horizon_step(ex.receding_horizon_step)
    assert torch.equal(torch.rand(3), expected)


def test_the_probes_take_their_seeds_through_probe_seed() -> None:
    from autograder import core

    ex = load(SOLUTION_07, list(UNIT_CHECKS))
    plain_data = checks_07.probe_chunk_demos(ex.chunk_demos)
    core.set_probe_salt(12345)
    try:
        salted = checks_07.probe_chunk_demos(ex.chunk_demos)
        steps = checks_07.probe_receding_horizon_step(ex.receding_horizon_step)
    finally:
        core.set_probe_salt(0)
    assert [r["lengths"] for r in salted.values()] != [r["lengths"] for r in plain_data.values()]
    assert all("actions" in r for r in steps.values())


@pytest.mark.parametrize("case", ["visible", "hidden"])
def test_histories_are_checked_when_each_episode_plans_in_a_call_of_its_own(case: str, tmp_path: Path) -> None:
    """One chunk_fn call per replanning episode is accepted (the same plans); its histories are still compared."""
    loops = RIGHT["receding_horizon_step_loops"]["receding_horizon_step"]
    zero_padded = loops.replace("history[b] = obs[b].expand_as(history[b])",
                                "history[b] = torch.cat([torch.zeros_like(history[b, 1:]), obs[b:b + 1]])")
    assert zero_padded != loops
    ex = load(replace_cells(SOLUTION_07, tmp_path / f"{NOTEBOOK}.ipynb", {"receding_horizon_step": zero_padded}),
              ["receding_horizon_step"])
    with pytest.raises(AssertionError, match="padded with zeros"):
        _judge("receding_horizon_step", ex.receding_horizon_step, case)


def test_values_a_rounding_away_fail_with_a_message_not_a_grader_error() -> None:
    """The right rows and actions, carried through arithmetic that moves them by a rounding error: an
    AssertionError that says so (a StopIteration in the judge used to be a grader error)."""
    ex = load(SOLUTION_07, list(UNIT_CHECKS))

    def nudged_step(obs, history, plan, k, chunk_fn, action_horizon):
        action, history, plan, k = ex.receding_horizon_step(obs, history, plan, k, chunk_fn, action_horizon)
        return action.double() + 1e-6, history, plan, k

    def nudged_chunks(obs, act, episode_starts, obs_horizon, pred_horizon):
        x, y = ex.chunk_demos(obs, act, episode_starts, obs_horizon, pred_horizon)
        return x.double() * (1 + 1e-11), y

    with pytest.raises(AssertionError, match="not exactly the plan's values"):
        _judge("receding_horizon_step", nudged_step, "visible")
    with pytest.raises(AssertionError, match="not exactly the input's values"):
        _judge("chunk_demos", nudged_chunks, "visible")
