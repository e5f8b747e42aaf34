"""Notebook 06 (DAgger and intervention): the corpus has the issue's five mistakes of dagger, the probes see what
the judges judge, and the integration check passes. (The reference passes its checks and typical wrong answers
are rejected by the right check with a message that names the mistake: ``tests/checks/test_wrong_answers.py``, over
``tests/wrong/corpus_06.py``.)"""

from __future__ import annotations

from pathlib import Path

import pytest

from autograder import checks_06
from course_il.exercises import load
from wrong.build import replace_cells
from wrong.corpus_06 import CORPUS, NOTEBOOK, SOLUTION

CHECKS = ("dagger", "hg_dagger")


def test_the_issues_five_mistakes_of_dagger_are_in_the_corpus() -> None:
    # (its minimum per exercise and unique names: tests/checks/test_wrong_answers.py)
    names = {w.name for w in CORPUS if w.check == "dagger"}
    assert {"labels_with_learner_actions", "replaces_the_dataset", "expert_regardless_of_beta", "never_retrains",
            "drops_the_demonstrations"} <= names


@pytest.mark.parametrize("case", ["visible", "hidden"])
def test_the_probes_see_failures_mixtures_and_a_learner_that_changes(case: str) -> None:
    """What the judges can only judge if it happens: episodes that fail (n_unsafe), rounds with 0 < beta < 1 whose
    episodes mix both drivers step by step, and rounds driven by a learner each fit changed (a frozen copy shows)."""
    ex = load(SOLUTION, list(CHECKS))
    hidden = case == "hidden"
    data = checks_06.probe_dagger(ex.dagger, hidden=hidden)
    cfg = data["config"]
    rounds = checks_06._rounds_of(data, len(cfg["betas"]), cfg["episodes_per_round"])
    failed = [any(s["failed"] for s in ep["steps"]) for ep in data["episodes"]]
    assert 0 < sum(failed) < len(failed)
    mixed = [i for i, b in enumerate(cfg["betas"]) if 0 < b < 1]
    assert mixed and all(any(len({s["driver"] for s in ep["steps"]}) == 2 for ep in rounds[i]) for i in mixed)
    tables = [f["table"] for f in data["fits"]]
    assert any(t != tables[0] for t in tables[1:-1])  # a learner that its fits changed drives some round
    for run in checks_06.probe_hg_dagger(ex.hg_dagger, hidden=hidden).values():
        failed = [any(s["failed"] for s in ep["steps"]) for ep in run["episodes"]]
        assert 0 < sum(failed) < len(failed)
    main = checks_06.probe_hg_dagger(ex.hg_dagger, hidden=hidden)["main"]
    assert any(f["table"] != main["fits"][0]["table"] for f in main["fits"][1:-1])


def test_probe_data_show_both_drivers_and_real_mistakes_of_the_learner() -> None:
    """The check can fail: its learner errs (so learner-labelled rows differ from the expert's) and, in HG-DAgger,
    both the expert and the learner drive."""
    ex = load(SOLUTION, list(CHECKS))
    data = checks_06.probe_dagger(ex.dagger, hidden=True)
    rounds = data["segments"][1:]
    assert {s["driver"] for s in rounds[0]["steps"]} == {"expert"} and {s["driver"] for s in rounds[3]["steps"]} == {"learner"}
    hg = checks_06.probe_hg_dagger(ex.hg_dagger)["main"]
    drivers = {s["driver"] for s in hg["steps"]}
    assert drivers == {"expert", "learner"} and hg["interventions"] >= 2


@pytest.mark.slow
def test_dagger_integration_passes_with_the_reference_and_fails_without_aggregation(tmp_path: Path) -> None:
    ex = load(SOLUTION, ["dagger"])
    data = checks_06.probe_dagger_integration(ex.dagger)
    checks_06.judge_dagger_integration(data)
    assert data["dagger"]["successes"] >= 90 and data["bc"]["successes"] < data["dagger"]["successes"]
    wrong = next(w for w in CORPUS if w.name == "never_retrains")
    bad = load(replace_cells(SOLUTION, tmp_path / f"{NOTEBOOK}.ipynb", {wrong.cell: wrong.source}), ["dagger"])
    with pytest.raises(AssertionError, match="threshold"):
        checks_06.judge_dagger_integration(checks_06.probe_dagger_integration(bad.dagger))


def test_the_integration_probe_takes_torchs_seed_through_the_probe_salt() -> None:
    """As every notebook's integration probe (``core.isolated_rng``): the instructor's salt moves the global torch
    seed a student's dagger sees, the same salt gives the same draws, and the caller's RNG is left alone."""
    import torch

    from autograder import core

    seen: list[list[float]] = []

    def dagger(env, expert, policy, fit_fn, demos, n_rounds, episodes_per_round, beta_schedule, seed):
        seen.append(torch.randn(3).tolist())  # a stray global draw
        return type("Result", (), {"n_expert_labels": 0})()

    torch.manual_seed(123)
    before = torch.randn(3)
    torch.manual_seed(123)
    for salt in (0, 7, 7):
        core.set_probe_salt(salt)
        try:
            checks_06.probe_dagger_integration(dagger)
        finally:
            core.set_probe_salt(0)
    assert torch.equal(torch.randn(3), before)
    assert seen[0] != seen[1] and seen[1] == seen[2]
