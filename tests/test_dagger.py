"""Notebook 06 (DAgger and intervention): the reference passes its checks, typical wrong answers are rejected
by the right check with a message that names the mistake, and the integration check passes."""

from __future__ import annotations

from pathlib import Path

import pytest

from autograder import checks_06
from course_il.exercises import load
from wrong.build import ROOT, replace_cells
from wrong.corpus_06 import CORPUS, RIGHT, Wrong

NOTEBOOK = "06_dagger"
SOLUTION = ROOT / "solutions" / f"{NOTEBOOK}.ipynb"
CHECKS = ("dagger", "hg_dagger")


def _judge(check_name: str, fn, case: str) -> None:
    check = checks_06.CHECKS[check_name]
    data = check.probe(fn, hidden=case == "hidden")
    check.judge(data, None, case == "hidden")


def test_corpus_has_at_least_three_wrong_answers_per_exercise() -> None:
    for name in CHECKS:
        assert sum(w.check == name for w in CORPUS) >= 3, name
    assert len({w.name for w in CORPUS}) == len(CORPUS)
    # the five mistakes of dagger are all in the corpus
    names = {w.name for w in CORPUS if w.check == "dagger"}
    assert {"labels_with_learner_actions", "replaces_the_dataset", "expert_regardless_of_beta", "never_retrains",
            "drops_the_demonstrations"} <= names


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
def test_correct_answers_written_differently_pass(name: str, case: str, tmp_path: Path) -> None:
    cell, source = RIGHT[name]
    ex = load(replace_cells(SOLUTION, tmp_path / f"{NOTEBOOK}.ipynb", {cell: source}), list(CHECKS))
    _judge(cell, ex[cell], case)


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
