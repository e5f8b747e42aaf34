"""GMMPolicy and its recipe: shapes, the std floor, acting modes, seeding, plug-ins (no answer in the kit)."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from course_il.exercises import load
from course_il.policies import TorchAgent
from course_il.policies.gmm import GMM_FAST, GMM_FULL, GMMPolicy, GMMRecipe, nll_loss

ROOT = Path(__file__).resolve().parents[2]
SOLUTION = ROOT / "solutions" / "02_gaussian_mixtures.ipynb"


@pytest.fixture(scope="module")
def ex():
    return load(SOLUTION, ["gmm_log_prob", "gmm_sample"])


def _policy(ex, K=3, seed=0, **kw):
    return GMMPolicy(4, 2, K, hidden=16, log_prob_fn=ex.gmm_log_prob, sample_fn=ex.gmm_sample, seed=seed, **kw)


def test_shapes_and_floor(ex) -> None:
    p = _policy(ex, K=3, min_std=0.1)
    obs = torch.randn(7, 4) * 50  # large inputs push the raw log-stds far below the floor
    logits, means, log_stds = p(obs)
    assert logits.shape == (7, 3) and means.shape == (7, 3, 2) and log_stds.shape == (7, 3, 2)
    assert torch.all(log_stds >= math.log(0.1) - 1e-6) and torch.all(log_stds <= p.max_log_std)
    assert p.log_prob(obs, torch.zeros(7, 2)).shape == (7,)
    with pytest.raises(ValueError, match="shape"):
        p(torch.zeros(7, 3))


def test_seed_fixes_the_weights_and_leaves_the_global_rng_alone(ex) -> None:
    torch.manual_seed(5)
    before = torch.random.get_rng_state()
    a, b = _policy(ex, seed=3), _policy(ex, seed=3)
    assert torch.equal(torch.random.get_rng_state(), before)
    assert all(torch.equal(x, y) for x, y in zip(a.parameters(), b.parameters()))
    assert not all(torch.equal(x, y) for x, y in zip(a.parameters(), _policy(ex, seed=4).parameters()))


def test_act_modes(ex) -> None:
    p = _policy(ex)
    obs = torch.randn(64, 4)
    g = lambda s: torch.Generator().manual_seed(s)  # noqa: E731
    s1, s2, s3 = p.act(obs, generator=g(0)), p.act(obs, generator=g(0)), p.act(obs, generator=g(1))
    assert s1.shape == (64, 2) and torch.equal(s1, s2) and not torch.equal(s1, s3)
    assert torch.all(s1.abs() <= 1.0)
    m = p.act(obs, mode="mean_of_likeliest")
    logits, means, _ = p(obs)
    k = logits.argmax(-1)
    assert torch.allclose(m, means[torch.arange(64), k].clamp(-1, 1))
    # a temperature near 0 samples (almost) the mean of the likeliest component
    cold = p.act(obs, generator=g(0), temperature=1e-4)
    assert torch.allclose(cold, m, atol=1e-3)
    with pytest.raises(ValueError, match="mode"):
        p.act(obs, mode="median")
    with pytest.raises(ValueError, match="temperature"):
        p.act(obs, temperature=0.0)


def test_torch_agent_samples_with_its_own_seeded_generator(ex) -> None:
    p = _policy(ex)
    obs = np.random.default_rng(0).normal(size=(5, 4)).astype(np.float32)
    a1 = TorchAgent(p, seed=1).act_batch(obs)
    a2 = TorchAgent(p, seed=1).act_batch(obs)
    assert np.array_equal(a1, a2) and not np.array_equal(a1, TorchAgent(p, seed=2).act_batch(obs))


def test_plug_ins_are_required_and_the_kit_holds_no_answer() -> None:
    p = GMMPolicy(4, 2, 3, hidden=8)
    with pytest.raises(RuntimeError, match="log_prob_fn"):
        p.log_prob(torch.zeros(1, 4), torch.zeros(1, 2))
    with pytest.raises(RuntimeError, match="sample_fn"):
        p.act(torch.zeros(1, 4))
    p.act(torch.zeros(1, 4), mode="mean_of_likeliest")  # needs no plug-in
    source = (ROOT / "course_il" / "policies" / "gmm.py").read_text()
    assert "logsumexp" not in source and "multinomial" not in source


def test_nll_training_fits_two_modes(ex) -> None:
    """The toy of notebook 01 (one state, targets -1 and +1): K=2 puts a component on each."""
    torch.manual_seed(0)
    s = torch.zeros(512, 1)
    a = torch.where(torch.rand(512, 1) < 0.5, -1.0, 1.0)
    p = GMMPolicy(1, 1, 2, hidden=32, log_prob_fn=ex.gmm_log_prob, sample_fn=ex.gmm_sample, seed=0)
    opt = torch.optim.Adam(p.parameters(), lr=1e-2)
    for _ in range(300):
        loss = nll_loss(p, s, a)
        opt.zero_grad()
        loss.backward()
        opt.step()
    logits, means, _ = p(s[:1])
    assert sorted(np.round(means[0, :, 0].detach().numpy(), 1).tolist()) == [-1.0, 1.0]
    assert torch.allclose(torch.softmax(logits, -1), torch.full((1, 2), 0.5), atol=0.1)


def test_recipe() -> None:
    from course_il.recipe import profile

    assert profile(False, "gmm") is GMM_FULL and profile(True, "gmm") is GMM_FAST
    assert GMM_FULL.n_components >= 2 and GMM_FULL.n_steps >= GMM_FAST.n_steps
    assert GMM_FULL.replace(n_components=1).n_components == 1
    for bad in ({"n_components": 0}, {"min_std": 0.0}, {"temperature": -1.0}, {"logit_scale": float("nan")}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            GMM_FULL.replace(**bad)
    assert isinstance(GMMRecipe.from_recipe(GMM_FULL), GMMRecipe)
    p = GMM_FULL.make_policy(3, 2, lambda *a: None, lambda *a, **k: None, seed=0)
    assert p.n_components == GMM_FULL.n_components and p.min_std == GMM_FULL.min_std


def test_experiment_helpers() -> None:
    from course_il.decisions import decision_obs
    from course_il.evaluate import fork_sides, side_share

    obs = decision_obs()
    assert obs.shape == (3,) and abs(obs[1]) < 1e-6
    t = type("T", (), {"final_info": {"fork_sides": "LRL"}})()
    assert fork_sides([t, t]) == {"L": 4, "R": 2} and side_share({"L": 4, "R": 2}) == pytest.approx(2 / 3)
    assert side_share({"L": 0, "R": 0}) is None


def test_init_means_from_demonstrated_actions(ex) -> None:
    act = torch.tensor([[0.45, 0.0]] * 50 + [[0.45, 0.9], [0.45, -0.88], [0.45, 0.45], [0.45, -0.44]])
    p = _policy(ex, K=5)
    centres = p.init_means_from(act)
    # the action nearest the average first, then the farthest from those chosen: both extremes, then the halves
    want = torch.tensor([[0.45, 0.0], [0.45, 0.9], [0.45, -0.88], [0.45, 0.45], [0.45, -0.44]])
    assert torch.allclose(centres, want)
    assert torch.allclose(p.means_head.bias.view(5, 2), centres)
    recipe = GMM_FULL.replace(n_components=3, hidden=16)
    q = recipe.make_policy(4, 2, ex.gmm_log_prob, ex.gmm_sample, seed=0, actions=act)
    assert torch.allclose(q.means_head.bias.view(3, 2), centres[:3])
    r = recipe.replace(mean_init="default").make_policy(4, 2, ex.gmm_log_prob, ex.gmm_sample, seed=0, actions=act)
    assert not torch.allclose(r.means_head.bias.view(3, 2), centres[:3])
