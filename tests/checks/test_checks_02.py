"""Notebook 02's checks beyond the wrong-answer corpus (``tests/checks/test_wrong_answers.py``) and what every notebook's
checks do alike (``tests/checks/test_checks_common.py``): the reference log-prob is torch's MixtureSameFamily, a correct
sampler that draws differently passes the statistical tests, and the integration check passes with the
reference."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from autograder import checks_02
from course_il.exercises import load
from wrong import corpus_02
from wrong.build import judge
from wrong.corpus_02 import NOTEBOOK, SOLUTION as SOLUTION_02

@pytest.fixture(scope="module")
def reference():
    return load(SOLUTION_02, list(corpus_02.UNITS))


@pytest.mark.requires_solutions(NOTEBOOK)
def test_log_prob_reference_is_mixture_same_family(reference) -> None:
    for spec in checks_02._LP_CASES["visible"].values():
        x = checks_02.lp_inputs(spec)
        got = reference.gmm_log_prob(*x)
        want = checks_02.reference_log_prob(*(t.double() for t in x))
        assert torch.allclose(got.double(), want, rtol=1e-5, atol=1e-5)
    # one component is a diagonal Gaussian
    x = checks_02.lp_inputs(checks_02._LP_CASES["visible"]["one_component"])
    normal = torch.distributions.Independent(torch.distributions.Normal(x[1][:, 0], x[2][:, 0].exp()), 1)
    assert torch.allclose(reference.gmm_log_prob(*x), normal.log_prob(x[3]), rtol=1e-5, atol=1e-5)


def test_a_correct_sampler_that_draws_differently_passes_the_statistical_tests() -> None:
    """Another correct sampler (inverse-CDF component choice, Box-Muller noise) gives other samples for the
    same generator; over 20 seeds it must pass every time (the tests' false-rejection rate is 1e-4)."""

    def other_sampler(offset: int):
        def gmm_sample(logits, means, log_stds, generator=None):
            B, K, D = means.shape
            g = torch.Generator().manual_seed(int(torch.randint(0, 2**31, (1,), generator=generator)) + offset)
            cdf = torch.softmax(logits.double(), -1).cumsum(-1)
            u = torch.rand(B, 1, generator=g, dtype=torch.float64)
            k = torch.searchsorted(cdf, u * cdf[:, -1:]).clamp(max=K - 1)  # (B, 1)
            idx = k.unsqueeze(-1).expand(B, 1, D)
            u1 = torch.rand(B, D, generator=g).clamp_min(1e-12)
            u2 = torch.rand(B, D, generator=g)
            noise = torch.sqrt(-2 * torch.log(u1)) * torch.cos(2 * np.pi * u2)
            return means.gather(1, idx).squeeze(1) + log_stds.gather(1, idx).squeeze(1).exp() * noise
        return gmm_sample

    for offset in range(20):
        for case in ("visible", "hidden"):
            judge(corpus_02, "gmm_sample", {"gmm_sample": other_sampler(offset)}, case)


# make test: test_gmm_grading grades the solution's 02.gmm_integration in the sandbox (its 60 s limit), and
# notebook 02's run passes its check cell
@pytest.mark.requires_solutions(NOTEBOOK)
@pytest.mark.slow
@pytest.mark.exhaustive
def test_integration_passes_with_the_reference(reference) -> None:
    check = checks_02.CHECKS["gmm_integration"]
    data = check.probe(reference.gmm_log_prob, reference.gmm_sample)
    check.judge(data, None, False)
    assert data["seconds_total"] < 60
