import numpy as np
import pytest
import torch

from course_il.policies import MLP, MLPPolicy, TorchAgent


def test_mlp_policy_shapes_and_range():
    torch.manual_seed(0)
    policy = MLPPolicy(obs_dim=5, act_dim=2, hidden=16, depth=2)
    out = policy(torch.randn(7, 5) * 100)
    assert out.shape == (7, 2)
    assert torch.all(out.abs() <= 1.0)


def test_mlp_policy_rejects_wrong_obs_shape():
    policy = MLPPolicy(obs_dim=5, act_dim=2)
    with pytest.raises(ValueError, match=r"\(B, 5\)"):
        policy(torch.zeros(3, 4))


def test_mlp_rejects_bad_sizes():
    with pytest.raises(ValueError, match="positive sizes"):
        MLP(0, 2)


def test_width_sets_parameter_count():
    small, wide = MLPPolicy(4, 2, hidden=64), MLPPolicy(4, 2, hidden=256)
    n = lambda m: sum(p.numel() for p in m.parameters())  # noqa: E731
    assert n(small) == 4 * 64 + 64 + 64 * 64 + 64 + 64 * 2 + 2
    assert n(wide) > 10 * n(small)


def test_torch_agent_acts_like_the_network():
    torch.manual_seed(1)
    policy = MLPPolicy(3, 2, hidden=8)
    agent = TorchAgent(policy)
    obs = np.array([0.1, -0.2, 0.3], dtype=np.float32)
    act = agent.act(obs)
    assert act.shape == (2,) and act.dtype == np.float32
    with torch.no_grad():
        np.testing.assert_allclose(act, policy(torch.from_numpy(obs)[None])[0].numpy(), rtol=1e-6)
    np.testing.assert_allclose(agent.act_batch(obs[None]), act[None], rtol=1e-6)
