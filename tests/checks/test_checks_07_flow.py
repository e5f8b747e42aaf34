"""Notebook 07's flow-matching checks beyond the wrong-answer corpus (``tests/checks/test_wrong_answers.py``) and what
every notebook's checks do alike (``tests/checks/test_checks_common.py``): the exact velocity field the sampler's check
drives it with is ``E[a - a0 | a_tau]`` (against a Monte Carlo estimate), Euler steps on it recover the mixture,
and the probes take their seeds through the probe salt, which the judge rebuilds under."""

from __future__ import annotations

import numpy as np
import pytest

from autograder import checks_07_flow
from course_il.exercises import load
from wrong import corpus_07_flow
from wrong.corpus_07_flow import NOTEBOOK, SOLUTION as SOLUTION_07

pytestmark = pytest.mark.requires_solutions(NOTEBOOK)
UNITS = list(corpus_07_flow.UNITS)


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


def test_the_probes_take_their_seeds_through_probe_seed_and_the_judge_rebuilds_under_the_salt() -> None:
    from autograder import core

    ex = load(SOLUTION_07, UNITS)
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
