"""Notebook 03's checks beyond the wrong-answer corpus (``tests/checks/test_wrong_answers.py``) and what every notebook's
checks do alike (``tests/checks/test_checks_common.py``): the corpus has its undiscretize mistakes, the discretize probe
hits the inner bin edges exactly, and the known joint model and the chi-square test the judges use are right."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from autograder import checks_03
from wrong.corpus_03 import CORPUS


def test_corpus_has_at_least_five_wrong_answers_to_undiscretize() -> None:
    # undiscretize has no check of its own: the discretize check judges it (its minimum is in test_wrong_answers)
    assert sum(w.cell == "undiscretize" for w in CORPUS) >= 5


def test_the_discretize_probe_puts_values_exactly_on_inner_bin_edges() -> None:
    for case in ("visible", "hidden"):
        c = checks_03._DISC_CASES[case]["on_edges"]
        act, low, high, _ = checks_03._disc_inputs(c)
        pos = (act[c["B"] + 6:].astype(np.float64) - low) / (high.astype(np.float64) - low) * c["n_bins"]
        assert np.array_equal(pos, np.arange(1, c["n_bins"])[:, None] * np.ones_like(low)[None, :])


def test_known_joint_model_is_the_judges_model() -> None:
    """The torch model the probes call and the NumPy model the judges rebuild agree, and its
    conditionals multiply up to the joint table (so the brute-force reference is the joint itself)."""
    import itertools

    import numpy as np

    spec = checks_03._LP_CASES["visible"]["main"]
    model = checks_03.JointModel(spec)
    states, bins = checks_03._lp_inputs(spec)
    obs = model.obs(states)
    total = torch.zeros(len(states), dtype=torch.float64)
    for d in range(spec["D"]):
        logits = model.logits(obs, torch.from_numpy(bins[:, :d]).long())
        np.testing.assert_allclose(logits.numpy(), checks_03._np_logits(spec, states, bins[:, :d]), rtol=1e-4, atol=1e-4)
        total += torch.log_softmax(logits.double(), -1).gather(1, torch.from_numpy(bins[:, d:d + 1])).squeeze(1)
    joint = checks_03._np_joint(spec)
    np.testing.assert_allclose(total.numpy(), np.log(joint[states, checks_03._flat_index(bins, spec["N"])]), atol=1e-4)
    assert len(list(itertools.product(range(spec["N"]), repeat=spec["D"]))) * spec["C"] == len(states)


def test_chi_square_survival_function_matches_known_values() -> None:
    # chi-square quantiles: P(X >= 3.841) = 0.05 for df 1, P(X >= 15.507) = 0.05 for df 8
    assert checks_03.chi2_sf(3.841, 1) == pytest.approx(0.05, abs=1e-4)
    assert checks_03.chi2_sf(15.507, 8) == pytest.approx(0.05, abs=1e-4)


@pytest.mark.parametrize("hidden", [False, True])
def test_a_correct_sampler_with_other_seeds_passes_the_statistical_test(hidden: bool) -> None:
    """The chi-square tests' false-rejection rate is ALPHA_TOTAL per check run; a correct sampler under
    other generator seeds (here 8 runs) passes every time, and the test's power is seen in the corpus."""
    import numpy as np

    case = checks_03._SAMPLE_CASES["hidden" if hidden else "visible"]
    spec = case["model"]
    p = checks_03._np_joint(spec)
    states = checks_03._sample_states(case)
    for seed in range(8):
        g = torch.Generator().manual_seed(1000 + seed)
        joint = torch.from_numpy(p[states]).float()
        flat = torch.multinomial(joint, 1, generator=g).squeeze(1).numpy()
        counts = np.zeros_like(p, dtype=np.int64)
        np.add.at(counts, (states, flat), 1)
        for s in range(spec["C"]):
            assert checks_03.chi2_test(counts[s], p[s])[1] >= checks_03.ALPHA_TOTAL / (2 * spec["C"])
