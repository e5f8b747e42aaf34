"""Notebook 04's checks beyond the wrong-answer corpus (``tests/checks/test_wrong_answers.py``) and what every notebook's
checks do alike (``tests/checks/test_checks_common.py``): a wrong ddpm_step costs its own exercise only (the sampler's
check runs with a stand-in and says so), the exact noise predictor the sampler checks drive is the score of
the noised mixture, and the eta check: a DDIM without eta keeps its points and is told to add it, DDIM at eta = 1
on all steps is DDPM, and the step coefficients it reads off are eq. 12's."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from autograder import checks_04
from autograder.core import expected_for
from course_il.exercises import load
from wrong import corpus_04
from wrong.build import judge, replace_cells
from wrong.corpus_04 import CORPUS, NOTEBOOK, SOLUTION as SOLUTION_04

FUNCTIONS = list(dict.fromkeys(f for unit in corpus_04.UNITS for f in checks_04.CHECKS[unit].functions))
"""the notebook functions the unit checks take (ddim_eta takes ddim_sample)"""


@pytest.mark.requires_solutions(NOTEBOOK)
def test_a_wrong_step_does_not_fail_the_sampler_built_on_it(tmp_path: Path) -> None:
    # ddpm_sample calls the notebook's own ddpm_step: when that fails its own check, the sampler's check runs
    # with the grader's stand-in for it (autograder.core.install_stand_ins) and says so, so one mistake costs
    # one exercise; a wrong sampler on a wrong step still fails, with the same one-line note
    for name in ("step_variance_beta", "step_no_one_over_sqrt_alpha", "step_alphas_for_alphas_cumprod"):
        wrong = next(w for w in CORPUS if w.name == name)
        ex = load(replace_cells(SOLUTION_04, tmp_path / f"{name}.ipynb", {wrong.cell: wrong.source}), FUNCTIONS)
        check = checks_04.CHECKS["ddpm_sample"]
        data = check.probe(ex.ddpm_sample)
        assert [r["name"] for r in data["stand_ins"]] == ["ddpm_step"], data["stand_ins"]
        check.judge(data, expected_for(NOTEBOOK, "ddpm_sample", "visible"), False)
    sampler = next(w for w in CORPUS if w.name == "ddpm_forward_order")
    step = next(w for w in CORPUS if w.name == "step_variance_beta")
    ex = load(replace_cells(SOLUTION_04, tmp_path / "both.ipynb", {sampler.cell: sampler.source, step.cell: step.source}),
              FUNCTIONS)
    with pytest.raises(AssertionError) as exc:
        judge(corpus_04, "ddpm_sample", ex, "visible")
    assert sampler.says in str(exc.value)
    assert str(exc.value).splitlines()[-1] == ("note: `ddpm_step` fails its own check; `ddpm_sample` was graded with "
                                               "a correct stand-in for it")


def test_exact_predictor_is_the_score_of_the_noised_mixture() -> None:
    # finite differences of log p_t against the closed-form predictor: eps* = -sqrt(1 - ab) grad log p_t
    ac = torch.tensor([0.9, 0.5, 0.1], dtype=torch.float64).numpy()
    model = checks_04.MixtureEps([0.3, 0.7], [[0.5, -0.5], [-0.5, 0.5]], 0.2, ac)
    obs = torch.tensor([[0.1, -0.2]])
    x = torch.tensor([[0.3, 0.1]], dtype=torch.float64)
    for t in range(3):
        ab = float(ac[t])
        var = ab * 0.2 ** 2 + 1 - ab

        def log_p(y: torch.Tensor) -> torch.Tensor:
            mu = torch.tensor([[0.5, -0.5], [-0.5, 0.5]], dtype=torch.float64) + obs.double()
            comp = -0.5 * ((y - ab ** 0.5 * mu) ** 2).sum(-1) / var
            return torch.logsumexp(torch.log(torch.tensor([0.3, 0.7], dtype=torch.float64)) + comp, 0)

        y = x[0].clone().requires_grad_(True)
        log_p(y).backward()
        eps = model(obs, x.float(), torch.tensor([t]))[0].double()
        assert torch.allclose(eps, -(1 - ab) ** 0.5 * y.grad, atol=1e-5)


@pytest.mark.requires_solutions(NOTEBOOK)
@pytest.mark.parametrize("case", ["visible", "hidden"])
def test_the_wide_mixture_takes_the_reference_beyond_one(case: str) -> None:
    """The probes see what the checks judge: DDIM samples beyond +-1, where a clipped x0_hat cannot go, and a
    timestep handed to eps_model as an int64 tensor. (ddpm_step and ddim_sample written another way than the
    reference, ``RIGHT`` in ``tests/wrong/corpus_04.py``, pass their checks: ``tests/checks/test_wrong_answers.py``.)"""
    ref = load(SOLUTION_04, ["ddim_sample", "ddpm_step"])
    wide = checks_04.probe_ddim_sample(ref.ddim_sample, hidden=case == "hidden")["wide"]
    values = np.abs(np.asarray(wide["values"]))
    assert values.max() > 1.3 and (values > 1).mean() > 0.5
    step = checks_04.probe_ddpm_step(ref.ddpm_step, hidden=case == "hidden")
    assert all(rec["model_t_kind"]["dtype"] == "int64" for rec in step["steps"].values())


@pytest.mark.requires_solutions(NOTEBOOK)
def test_a_ddim_without_eta_keeps_its_points_and_is_told_to_add_the_parameter(tmp_path: Path) -> None:
    # the contract before eta: ddim_sample(eps_model, obs, act_dim, alphas_cumprod, n_steps, generator=None),
    # deterministic; it passes the DDIM check as before, and the eta check says what to add (no TypeError)
    wrong = next(w for w in CORPUS if w.name == "eta_not_in_signature")
    ex = load(replace_cells(SOLUTION_04, tmp_path / "no_eta.ipynb", {wrong.cell: wrong.source}), ["ddim_sample"])
    for case in ("visible", "hidden"):
        judge(corpus_04, "ddim_sample", ex, case)
        with pytest.raises(AssertionError) as exc:
            judge(corpus_04, "ddim_eta", ex, case)
        assert "add eta=0.0 to the signature" in str(exc.value)
        got = next(line for line in str(exc.value).splitlines() if line.lstrip().startswith("got:"))
        assert "ddim_sample(eps_model" in got and "eta" not in got  # the student's own signature, as it is


@pytest.mark.requires_solutions(NOTEBOOK)
@pytest.mark.parametrize("hidden", [False, True])
def test_ddim_at_eta_1_on_all_steps_is_ddpm(hidden: bool) -> None:
    # Song et al. 2021: with eta = 1 every step's noise is DDPM's posterior variance, so on all T steps DDIM is
    # DDPM, draw for draw (the starting noise, then one per step but the last): the eta check's "full" run
    ref = load(SOLUTION_04, ["ddpm_sample", "ddim_sample"])
    ddpm = checks_04.probe_ddpm_sample(ref.ddpm_sample, hidden=hidden)["main"]
    ddim = checks_04.probe_ddim_eta(ref.ddim_sample, hidden=hidden)["full"]
    assert np.allclose(ddim["values"], ddpm["values"], atol=1e-5)
    assert np.allclose(ddim["stds"], ddpm["stds"], rtol=1e-4)


@pytest.mark.requires_solutions(NOTEBOOK)
@pytest.mark.parametrize("hidden", [False, True])
def test_the_step_coefficients_are_those_of_eq_12(hidden: bool) -> None:
    # what the eta check reads off with its noise predictor, against Song et al.'s eq. 12 written out here
    ref = load(SOLUTION_04, ["ddim_sample"])
    data = checks_04.probe_ddim_eta(ref.ddim_sample, hidden=hidden)
    for key in ("steps", "steps_eta0"):
        rec = data[key]
        eta, ac = rec["eta"], np.asarray(rec["ac"], dtype=np.float64)
        ts = [int(round(v)) for v in np.linspace(rec["T"] - 1, 0, rec["n_steps"])]
        assert rec["n_draws"] == (rec["n_steps"] if eta > 0 else 1)
        assert max(rec["residuals"]) == checks_04.RESIDUAL_FLOOR  # float32 rounding only, recorded at the floor
        for i, (a, b, c) in enumerate(rec["coefficients"]):
            ab, abn = ac[ts[i]], (ac[ts[i + 1]] if i + 1 < len(ts) else 1.0)
            sigma = eta * np.sqrt((1 - abn) / (1 - ab)) * np.sqrt(1 - ab / abn)
            assert np.isclose(a, np.sqrt(abn / ab), rtol=1e-4)
            assert np.isclose(b, np.sqrt(1 - abn - sigma ** 2) - np.sqrt(abn * (1 - ab) / ab), rtol=1e-4, atol=1e-5)
            assert np.isclose(c, sigma if i + 1 < len(ts) else 0.0, rtol=1e-4, atol=1e-6)
