"""Notebook 07's flow-matching checks can fail: every typical wrong answer is rejected by the check meant for
it, with a message that names the mistake, and correct answers written another way pass.

The corpus (``tests/wrong/corpus_07_flow.py``) edits one mistake into one reference cell of
``solutions/07_pusht.ipynb``. Also here: the exact velocity field the sampler's check drives it with is
``E[a - a0 | a_tau]`` (against a Monte Carlo estimate), and Euler steps on it recover the mixture.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from autograder import checks_07_flow
from autograder.core import expected_for
from course_il.exercises import load
from wrong.build import replace_cells
from wrong.corpus_07_flow import CORPUS, RIGHT, SOLUTION_07, Wrong

pytestmark = pytest.mark.requires_solutions("07_pusht")
NOTEBOOK = "07_pusht"
CHECKS = ("flow_matching_loss", "flow_sample")


def _judge(check_name: str, fn, case: str) -> None:
    check = checks_07_flow.CHECKS[check_name]
    data = check.probe(fn, hidden=case == "hidden")
    check.judge(data, expected_for(NOTEBOOK, check_name, case), case == "hidden")


def test_corpus_has_at_least_eight_wrong_answers_per_exercise() -> None:
    for name in CHECKS:
        assert sum(w.check == name for w in CORPUS) >= 8, name
    assert len({(w.check, w.name) for w in CORPUS}) == len(CORPUS)


@pytest.mark.parametrize("case", ["visible", "hidden"])
def test_reference_passes_its_own_checks(case: str) -> None:
    ex = load(SOLUTION_07, list(CHECKS))
    for name in CHECKS:
        _judge(name, ex[name], case)


@pytest.mark.parametrize("case", ["visible", "hidden"])
@pytest.mark.parametrize("wrong", CORPUS, ids=lambda w: f"{w.check}-{w.name}")
def test_wrong_answer_is_rejected_by_its_check(wrong: Wrong, case: str, tmp_path: Path) -> None:
    nb = replace_cells(SOLUTION_07, tmp_path / f"{NOTEBOOK}.ipynb", {wrong.cell: wrong.source})
    ex = load(nb, [wrong.cell])
    with pytest.raises(AssertionError) as exc:
        _judge(wrong.check, ex[wrong.check], case)
    message = str(exc.value)
    assert wrong.says.lower() in message.lower(), message
    assert "expected:" in message and "hint:" in message, message


@pytest.mark.parametrize("case", ["visible", "hidden"])
@pytest.mark.parametrize("name", list(RIGHT))
def test_correct_answers_written_differently_pass(name: str, case: str, tmp_path: Path) -> None:
    cells = RIGHT[name]
    ex = load(replace_cells(SOLUTION_07, tmp_path / f"{name}.ipynb", cells), list(cells))
    for check in cells:
        _judge(check, ex[check], case)


def test_the_exact_field_is_the_conditional_expectation_of_the_velocity() -> None:
    """v*(x, tau) = E[a - a0 | a_tau = x], against a Monte Carlo estimate (pairs whose a_tau falls near x)."""
    rng = np.random.default_rng(0)
    w, mu, s = np.array([0.3, 0.7]), np.array([[0.8, -0.2], [-0.5, 0.6]]), 0.15
    n = 1_000_000
    k = rng.choice(2, size=n, p=w)
    a = mu[k] + s * rng.normal(size=(n, 2))
    a0 = rng.normal(size=(n, 2))
    for tau in (0.0, 0.3, 0.7, 0.9):
        a_tau = tau * a + (1 - tau) * a0
        for x in a_tau[:3]:  # typical points of a_tau's distribution at this time
            near = np.linalg.norm(a_tau - x, axis=1) < 0.03
            assert near.sum() > 200, (tau, x, near.sum())
            mc = (a - a0)[near].mean(0)
            exact = checks_07_flow.mixture_velocity(x[None], tau, mu[None], w, s)[0]
            se = (a - a0)[near].std(0) / np.sqrt(near.sum())
            assert np.all(np.abs(mc - exact) < 5 * se + 0.05), (tau, x, mc, exact)


def test_euler_on_the_exact_field_recovers_the_mixture_and_one_step_gives_its_mean() -> None:
    mix = {"weights": [0.5, 0.5], "means": [[-0.6, 0.4], [0.6, -0.4]], "std": 0.1}
    start = np.random.default_rng(1).normal(size=(4000, 2))
    shift = np.zeros_like(start)
    x = checks_07_flow.euler_reference(start, shift, mix, 200)
    left = x[:, 0] < 0
    assert abs(left.mean() - 0.5) < 0.03
    assert np.allclose(x[left].mean(0), [-0.6, 0.4], atol=0.02) and np.allclose(x[~left].mean(0), [0.6, -0.4], atol=0.02)
    assert 0.09 < x[left].std(0).mean() < 0.11
    one = checks_07_flow.euler_reference(start, shift, mix, 1)
    assert np.allclose(one, 0.0, atol=1e-12)  # from tau = 0 one step of v* = E[a] - x lands on E[a]


def test_in_process_checks_are_the_notebook_front_end(capfd) -> None:
    ex = load(SOLUTION_07, list(CHECKS))
    checks_07_flow.check_flow_matching_loss(ex.flow_matching_loss, hidden=True)
    checks_07_flow.check_flow_sample(ex.flow_sample)
    out = capfd.readouterr()
    assert "check_flow_matching_loss: all hidden checks passed" in out.out
    assert "check_flow_sample: all visible checks passed" in out.out
    assert out.err == ""


def test_checks_leave_the_callers_random_state_alone() -> None:
    ex = load(SOLUTION_07, list(CHECKS))
    torch.manual_seed(123)
    expected = torch.rand(3)
    torch.manual_seed(123)
    checks_07_flow.check_flow_matching_loss(ex.flow_matching_loss)
    checks_07_flow.check_flow_sample(ex.flow_sample)
    assert torch.equal(torch.rand(3), expected)


def test_the_probes_take_their_seeds_through_probe_seed_and_the_judge_rebuilds_under_the_salt() -> None:
    from autograder import core

    ex = load(SOLUTION_07, list(CHECKS))
    plain_loss = checks_07_flow.probe_flow_matching_loss(ex.flow_matching_loss)
    plain_sample = checks_07_flow.probe_flow_sample(ex.flow_sample)
    with core.salted(12345):
        loss = checks_07_flow.probe_flow_matching_loss(ex.flow_matching_loss)
        sample = checks_07_flow.probe_flow_sample(ex.flow_sample)
        checks_07_flow.judge_flow_matching_loss(loss, loss)
        checks_07_flow.judge_flow_sample(sample, sample)
    assert loss["main"]["run"]["value"] != plain_loss["main"]["run"]["value"]
    assert sample["few"]["values"] != plain_sample["few"]["values"]
    with pytest.raises(AssertionError):  # salted data judged without the salt: the rebuilt draws differ
        checks_07_flow.judge_flow_matching_loss(loss, loss)
