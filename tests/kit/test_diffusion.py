"""The diffusion head of notebook 04: the eps-network, the policy's plug-ins, normalisation and clipping,
the recipe, and (slow) grading of the solution and the release."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from course_il.exercises import load
from course_il.policies.diffusion import (DIFFUSION_FAST, DIFFUSION_FULL, DiffusionPolicy, DiffusionRecipe, EpsNet,
                                          diffusion_bc_loss)

ROOT = Path(__file__).resolve().parents[2]
SOLUTION = ROOT / "solutions" / "04_diffusion.ipynb"
RELEASE = ROOT / "notebooks" / "04_diffusion.ipynb"


@pytest.fixture(scope="module")
def ex():
    return load(SOLUTION)


def _policy(ex, T: int = 10, **kw) -> DiffusionPolicy:
    torch.manual_seed(0)
    return DiffusionPolicy(EpsNet(3, 2, hidden=16, depth=2), ex.cosine_beta_schedule(T), loss_fn=ex.diffusion_loss,
                           ddpm_sample=ex.ddpm_sample, ddim_sample=ex.ddim_sample, **kw)


def test_eps_net_shapes_and_timestep_forms() -> None:
    net = EpsNet(3, 2, hidden=8, depth=1)
    obs, x = torch.zeros(4, 3), torch.zeros(4, 2)
    assert net(obs, x, torch.arange(4)).shape == (4, 2)
    assert torch.equal(net(obs, x, 3), net(obs, x, torch.full((4,), 3)))
    with pytest.raises(ValueError, match="x_t of shape"):
        net(obs, torch.zeros(4, 3), torch.arange(4))
    with pytest.raises(ValueError, match="one timestep per row"):
        net(obs, x, torch.arange(3))


def test_policy_acts_inside_the_box_reproducibly_with_both_samplers(ex) -> None:
    policy = _policy(ex, act_low=-0.5, act_high=0.5)
    obs = torch.randn(64, 3)
    for kw in ({"sampler": "ddpm"}, {"sampler": "ddim", "n_steps": 4}):
        a = policy.act(obs, generator=torch.Generator().manual_seed(1), **kw)
        b = policy.act(obs, generator=torch.Generator().manual_seed(1), **kw)
        assert a.shape == (64, 2) and torch.equal(a, b)
        assert a.min() >= -0.5 and a.max() <= 0.5
    assert policy.n_network_passes("ddpm") == 10 and policy.n_network_passes("ddim", 4) == 4
    with pytest.raises(ValueError, match="n_steps"):
        policy.act(obs, sampler="ddim", n_steps=11)
    with pytest.raises(ValueError, match="sampler"):
        policy.act(obs, sampler="euler")


def test_ddim_eta_reaches_the_sampler_only_when_it_is_not_zero(ex) -> None:
    seen = []

    def deterministic(eps_model, obs, act_dim, alphas_cumprod, n_steps, generator=None):  # the contract before eta
        seen.append(None)
        return ex.ddim_sample(eps_model, obs, act_dim, alphas_cumprod, n_steps, generator)

    def with_eta(eps_model, obs, act_dim, alphas_cumprod, n_steps, generator=None, **kw):
        seen.append(kw.get("eta"))
        return ex.ddim_sample(eps_model, obs, act_dim, alphas_cumprod, n_steps, generator, **kw)

    obs = torch.randn(32, 3)
    policy = _policy(ex)
    policy._ddim = deterministic
    assert policy.ddim_eta == 0.0 and policy.act(obs, sampler="ddim", n_steps=4).shape == (32, 2)
    assert seen == [None]  # eta = 0: called as before, so a deterministic ddim_sample keeps working
    policy = _policy(ex, ddim_eta=1.0)
    policy._ddim = with_eta
    g = lambda: torch.Generator().manual_seed(3)  # noqa: E731
    a1 = policy.act(obs, generator=g(), sampler="ddim", n_steps=4)
    a0 = policy.act(obs, generator=g(), sampler="ddim", n_steps=4, eta=0)   # act's eta overrides ddim_eta
    a05 = policy.act(obs, generator=g(), sampler="ddim", n_steps=4, eta=0.5)
    assert seen[1:] == [1.0, None, 0.5]  # eta = 0 is not passed on
    assert torch.equal(a1, policy.act(obs, generator=g(), sampler="ddim", n_steps=4))
    assert not torch.allclose(a1, a0) and not torch.allclose(a05, a0)
    for bad in (-0.1, float("nan"), float("inf"), True, "1"):
        with pytest.raises(ValueError, match="eta must be a finite number >= 0"):
            policy.act(obs, sampler="ddim", eta=bad)
    with pytest.raises(ValueError, match="ddim_eta must be a finite number >= 0"):
        _policy(ex, ddim_eta=-1.0)
    with pytest.raises(ValueError, match="DDIM's"):
        policy.act(obs, sampler="ddpm", eta=1.0)


def test_loss_is_on_standardised_actions_and_trains(ex) -> None:
    policy = _policy(ex)
    act = torch.tensor([[0.45, 0.3], [0.45, -0.3], [0.45, 0.1], [0.45, -0.1]])
    policy.normalize_to(act)
    assert torch.allclose(policy.center, torch.tensor([0.45, 0.0]))
    assert policy.scale[0] == DiffusionPolicy.MIN_HALF_RANGE  # a constant dimension is not blown up
    obs = torch.randn(4, 3)
    loss = diffusion_bc_loss(policy, obs, act)
    assert loss.shape == () and loss.requires_grad
    loss.backward()
    assert all(p.grad is not None for p in policy.eps_net.parameters())


def test_clipped_denoiser_keeps_the_implied_clean_action_in_the_box(ex) -> None:
    policy = _policy(ex, T=20)
    policy.normalize_to(torch.tensor([[0.0, -0.2], [0.5, 0.2]]))
    model = policy.denoiser()
    obs, x = torch.randn(16, 3), 3 * torch.randn(16, 2)
    for t in (0, 10, 19):
        ab = policy.alphas_cumprod[t]
        eps = model(obs, x, torch.full((16,), t))
        x0 = (x - (1 - ab).sqrt() * eps) / ab.sqrt()
        low = (policy.act_low - policy.center) / policy.scale
        high = (policy.act_high - policy.center) / policy.scale
        assert torch.all(x0 >= low - 1e-3) and torch.all(x0 <= high + 1e-3)
    policy.clip_denoised = False
    assert policy.denoiser() is policy.eps_net


def test_recipe_validates_and_describes() -> None:
    assert DIFFUSION_FULL.T == 100 and DIFFUSION_FULL.ddim_steps == 10 and len(DIFFUSION_FULL.train_seeds) >= 5
    assert DIFFUSION_FAST.T <= DIFFUSION_FULL.T
    with pytest.raises(ValueError, match="ddim_steps"):
        DIFFUSION_FULL.replace(ddim_steps=101)
    with pytest.raises(ValueError, match="T must be"):
        DiffusionRecipe(T=0)
    assert "T = 100" in DIFFUSION_FULL.describe()


@pytest.mark.parametrize("eta", [-0.5, float("nan"), float("inf"), True, "1", None])
def test_recipe_rejects_a_bad_ddim_eta(eta) -> None:
    with pytest.raises(ValueError, match="DiffusionRecipe.ddim_eta must be a finite number >= 0"):
        DiffusionRecipe(ddim_eta=eta)


def test_recipe_samples_ddim_at_its_eta(ex) -> None:
    # the profiles sample DDIM at eta = 1 (docs/exercises.md, C2-diffusion); make_policy hands it to the policy
    from course_il.policies.diffusion import DIFFUSION_DEFAULT, make_policy

    assert DIFFUSION_FULL.ddim_eta == DIFFUSION_DEFAULT.ddim_eta == 1.0 and DIFFUSION_FAST.ddim_eta == 0.0
    assert DiffusionRecipe().ddim_eta == 0.0 and DiffusionRecipe(ddim_eta=2).ddim_eta == 2
    assert "DDIM 10 steps at eta 1" in DIFFUSION_FULL.describe()
    assert "at eta 0" in DIFFUSION_FULL.replace(ddim_eta=0.0).describe()
    policy = make_policy(ex, 3, 2, DIFFUSION_FULL.replace(hidden=16, depth=1), seed=0)
    assert policy.ddim_eta == 1.0


@pytest.mark.parametrize("ema", [1.0, True, 0, 1.5, -0.5, "0.999"])
def test_recipe_rejects_a_bad_ema(ema) -> None:
    with pytest.raises(ValueError, match="DiffusionRecipe.ema must be"):
        DiffusionRecipe(ema=ema)


def test_recipe_takes_an_ema_and_names_it_only_when_set() -> None:
    assert DiffusionRecipe(ema=0.999).ema == 0.999 and DiffusionRecipe(ema=None).ema is None
    assert "EMA 0.999" in DIFFUSION_FULL.replace(ema=0.999).describe()
    assert DIFFUSION_FULL.ema is None and "EMA" not in DIFFUSION_FULL.describe()


# make test: the nbgrader round trip of 04 grades the solved release in full and the untouched one 0 with
# course-il grade
@pytest.mark.slow
@pytest.mark.exhaustive
def test_solution_grades_full_marks_and_the_release_zero() -> None:
    from autograder import contract
    from autograder.grading import grade_notebook

    unit = [e.id for e in contract.exercises("04_diffusion") if e.check != "diffusion_integration"]
    solved = grade_notebook(SOLUTION, exercise_ids=unit)
    assert all(r.status == "passed" for r in solved.results), [(r.exercise.id, r.message) for r in solved.results]
    released = grade_notebook(RELEASE, exercise_ids=unit)
    assert all(r.score == 0 for r in released.results)
