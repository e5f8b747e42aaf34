"""The binned heads of notebook 03 and the measurement behind claim C4 (decision states, styles)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from course_il.exercises import load
from course_il import decisions
from course_il.policies.autoregressive import (BINNED_FAST, AutoregressivePolicy, BinnedRecipe, FactorizedPolicy,
                                               binned_agent, nll_loss, plugins)

ROOT = Path(__file__).resolve().parents[2]
SOLUTION = ROOT / "solutions" / "03_autoregressive.ipynb"


@pytest.fixture(scope="module")
def ex():
    return load(SOLUTION, ["discretize", "undiscretize", "ar_log_prob", "ar_sample"])


def _heads(ex, n_bins: int = 5, obs_dim: int = 3, act_dim: int = 2):
    torch.manual_seed(0)
    return {"autoregressive": AutoregressivePolicy(obs_dim, act_dim, n_bins, hidden=16, **plugins(ex)),
            "factorized": FactorizedPolicy(obs_dim, act_dim, n_bins, hidden=16, **plugins(ex))}


def test_autoregressive_logits_fn_sees_the_earlier_bins_one_hot(ex) -> None:
    policy = _heads(ex, n_bins=4, act_dim=3)["autoregressive"]
    obs = torch.randn(5, 3)
    x0 = policy.encode(obs, torch.zeros(5, 0, dtype=torch.long))
    x2 = policy.encode(obs, torch.tensor([[1, 3]] * 5))
    assert x0.shape == x2.shape == (5, 3 + 2 * 4 + 3)
    assert torch.equal(x0[:, 3:11], torch.zeros(5, 8)) and torch.equal(x0[:, 11:], torch.tensor([[1.0, 0, 0]] * 5))
    assert torch.equal(x2[:, 3:11], torch.tensor([[0, 1.0, 0, 0, 0, 0, 0, 1]] * 5))  # bin 1 of dim 0, bin 3 of dim 1
    assert torch.equal(x2[:, 11:], torch.tensor([[0, 0, 1.0]] * 5))
    a = policy.logits_fn(obs, torch.tensor([[0]] * 5))
    b = policy.logits_fn(obs, torch.tensor([[3]] * 5))
    assert a.shape == (5, 4) and not torch.allclose(a, b)  # the earlier bin changes the logits
    with pytest.raises(ValueError, match="prev_bins"):
        policy.logits_fn(obs, torch.zeros(5, 3, dtype=torch.long))


def test_factorized_logits_fn_ignores_the_earlier_bins_values(ex) -> None:
    policy = _heads(ex)["factorized"]
    obs = torch.randn(4, 3)
    a = policy.logits_fn(obs, torch.tensor([[0]] * 4))
    b = policy.logits_fn(obs, torch.tensor([[4]] * 4))
    assert torch.equal(a, b) and torch.equal(a, policy.all_logits(obs)[:, 1])


@pytest.mark.parametrize("kind", ["autoregressive", "factorized"])
def test_log_prob_is_the_chain_rule_and_normalised(ex, kind: str) -> None:
    policy = _heads(ex, n_bins=3)[kind]
    obs = torch.randn(1, 3).repeat(9, 1)
    bins = torch.tensor([[i, j] for i in range(3) for j in range(3)])
    act = policy.centres(bins)
    assert torch.equal(policy.bins(act), bins)
    logp = policy.log_prob(obs, act)
    assert logp.shape == (9,)
    assert math.isclose(float(torch.logsumexp(logp.detach(), 0)), 0.0, abs_tol=1e-5)  # a distribution over the 9 combinations
    loss = nll_loss(policy, obs, act)
    loss.backward()
    assert all(p.grad is not None for p in policy.parameters())


@pytest.mark.parametrize("kind", ["autoregressive", "factorized"])
def test_act_is_seeded_and_greedy_at_temperature_zero(ex, kind: str) -> None:
    policy = _heads(ex)[kind]
    obs = torch.randn(64, 3)
    a1 = policy.act(obs, generator=torch.Generator().manual_seed(3))
    a2 = policy.act(obs, generator=torch.Generator().manual_seed(3))
    assert torch.equal(a1, a2) and a1.shape == (64, 2)
    centres = policy.centres(torch.arange(5).reshape(-1, 1).repeat(1, 2))[:, 0]
    assert torch.all(torch.isin(a1, centres))  # every action is a bin centre
    assert torch.equal(policy.act(obs, temperature=0.0), policy(obs))
    agent = binned_agent(policy, seed=3, temperature=1.0)
    assert np.array_equal(agent.act_batch(obs.numpy()), a1.numpy())


def test_heads_need_their_plugins() -> None:
    policy = AutoregressivePolicy(3, 2, 5, hidden=8)
    with pytest.raises(RuntimeError, match="ar_sample"):
        policy.act(torch.randn(2, 3))


def test_binned_recipe_validates_its_fields() -> None:
    from course_il.recipe import profile

    assert profile(True, "binned") is BINNED_FAST and BINNED_FAST.n_bins >= 2
    with pytest.raises(ValueError, match="n_bins"):
        BINNED_FAST.replace(n_bins=0)
    with pytest.raises(ValueError, match="temperature"):
        BINNED_FAST.replace(temperature=-1.0)
    assert BinnedRecipe.from_recipe(BINNED_FAST, n_bins=41).n_bins == 41


def test_style_of_names_the_style_within_tolerance() -> None:
    styles = np.array([[[0.0, -1.0], [1.0, 0.8], [-1.0, 0.8], [0.0, 0.0]]])  # (1, S=4, D=2)
    acts = np.array([[[0.1, -0.9], [0.9, 0.9], [-0.9, 0.7], [0.0, 0.1], [0.0, 0.8], [1.0, -1.0], [0.5, 0.5]]])
    assert decisions.style_of(acts, styles).tolist() == [[0, 1, 2, 3, -1, -1, -1]]


def test_decision_states_find_where_the_highway_styles_part() -> None:
    from course_il.data import collect_demos

    demos = collect_demos(decisions.HIGHWAY, "many", 6, seed=0, progress=False)
    ds = decisions.decision_states(demos)
    assert len(ds.obs) == 6 and ds.styles[-1] == "before" and ds.style_actions.shape == (6, 4, 2)
    spread = ds.style_actions[:, :3].max(axis=1) - ds.style_actions[:, :3].min(axis=1)
    assert np.all(spread.max(axis=1) > decisions.DISAGREE)
    # each demonstrator does what its own style does there: the demonstrators are never inconsistent
    assert decisions.demo_inconsistent_rate(ds, ds.demo_act) == 0.0


# make test: the nbgrader round trip of 03 (tests/notebooks/test_nbgrader_notebooks.py) passes test_ar_integration in
# nbgrader and in course-il grade
@pytest.mark.slow
@pytest.mark.exhaustive
def test_integration_check_passes_with_the_reference(ex) -> None:
    from autograder import checks_03

    data = checks_03.probe_ar_integration(ex["discretize"], ex["undiscretize"], ex["ar_log_prob"], ex["ar_sample"])
    checks_03.judge_ar_integration(data)
    assert data["success_rate"] >= checks_03.SUCCESS_MIN


def test_prediction_order_permutes_the_bins_not_the_actions(ex) -> None:
    torch.manual_seed(0)
    policy = AutoregressivePolicy(3, 2, 5, low=[-1.0, 0.0], high=[1.0, 4.0], hidden=8, order=(1, 0), **plugins(ex))
    act = torch.tensor([[0.9, 0.1], [-0.9, 3.9]])
    bins = policy.bins(act)
    assert bins.tolist() == [[0, 4], [4, 0]]  # column 0 is action dimension 1 (its own bounds), then dimension 0
    assert torch.allclose(policy.centres(bins), torch.tensor([[0.8, 0.4], [-0.8, 3.6]]))
    assert policy.act(torch.randn(4, 3), generator=torch.Generator().manual_seed(0))[:, 1].min() >= 0.0
    with pytest.raises(ValueError, match="permutation"):
        AutoregressivePolicy(3, 2, 5, hidden=8, order=(0, 0))
