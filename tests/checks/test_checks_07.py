"""Notebook 07's action-chunk checks beyond the wrong-answer corpus (``tests/checks/test_wrong_answers.py``) and what every
notebook's checks do alike (``tests/checks/test_checks_common.py``): the integration check replays the expert and rejects
a late chunk, the probes take their seeds through the probe salt, histories are compared when each episode plans
in a call of its own, and values a rounding error away fail with a message."""

from __future__ import annotations

from pathlib import Path

import pytest

from autograder import checks_07
from course_il.exercises import load
from wrong import corpus_07
from wrong.build import judge, replace_cells
from wrong.corpus_07 import CORPUS, NOTEBOOK, RIGHT, SOLUTION as SOLUTION_07

pytestmark = pytest.mark.requires_solutions(NOTEBOOK)
UNITS = list(corpus_07.UNITS)


def test_the_integration_check_replays_the_expert_and_rejects_a_late_chunk(tmp_path: Path) -> None:
    ex = load(SOLUTION_07, UNITS)
    data = checks_07.probe_chunk_integration(ex.chunk_demos, ex.receding_horizon_step)
    checks_07.judge_chunk_integration(data, None)
    assert data["replay_max_coverage"] == data["demo_max_coverage"]  # deterministic: an exact replay
    late = next(w for w in CORPUS if w.name == "chunk_off_by_one")
    bad = load(replace_cells(SOLUTION_07, tmp_path / "late.ipynb", {late.cell: late.source}), UNITS)
    data = checks_07.probe_chunk_integration(bad.chunk_demos, ex.receding_horizon_step)
    with pytest.raises(AssertionError, match="drift off"):
        checks_07.judge_chunk_integration(data, None)


def test_the_probes_take_their_seeds_through_probe_seed() -> None:
    from autograder import core

    ex = load(SOLUTION_07, UNITS)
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
        judge(corpus_07, "receding_horizon_step", ex, case)


def test_values_a_rounding_away_fail_with_a_message_not_a_grader_error() -> None:
    """The right rows and actions, carried through arithmetic that moves them by a rounding error: an
    AssertionError that says so (a StopIteration in the judge used to be a grader error)."""
    ex = load(SOLUTION_07, UNITS)

    def nudged_step(obs, history, plan, k, chunk_fn, action_horizon):
        action, history, plan, k = ex.receding_horizon_step(obs, history, plan, k, chunk_fn, action_horizon)
        return action.double() + 1e-6, history, plan, k

    def nudged_chunks(obs, act, episode_starts, obs_horizon, pred_horizon):
        x, y = ex.chunk_demos(obs, act, episode_starts, obs_horizon, pred_horizon)
        return x.double() * (1 + 1e-11), y

    with pytest.raises(AssertionError, match="not exactly the plan's values"):
        judge(corpus_07, "receding_horizon_step", {"receding_horizon_step": nudged_step}, "visible")
    with pytest.raises(AssertionError, match="not exactly the input's values"):
        judge(corpus_07, "chunk_demos", {"chunk_demos": nudged_chunks}, "visible")
