"""The flow-matching head (``course_il.policies.flow``) with notebook 07's reference functions as plug-ins:
it learns a two-mode action distribution, samples reproducibly from a generator, and validates its inputs."""

from __future__ import annotations

import pytest
import torch

from course_il.exercises import load
from course_il.policies.flow import FlowPolicy, VelocityNet, flow_bc_loss
from wrong.build import ROOT

pytestmark = pytest.mark.requires_solutions("07_pusht")


@pytest.fixture(scope="module")
def ex():
    return load(ROOT / "solutions" / "07_pusht.ipynb", ["flow_matching_loss", "flow_sample"])


def test_the_flow_head_learns_both_modes_of_a_bimodal_action(ex) -> None:
    g = torch.Generator().manual_seed(0)
    obs = torch.zeros(2048, 1)
    act = torch.where(torch.rand(2048, 1, generator=g) < 0.5, -0.5, 0.5) + 0.03 * torch.randn(2048, 1, generator=g)
    policy = FlowPolicy.from_exercises(ex, 1, 1, hidden=64, depth=2, seed=0, n_steps=20).normalize_to(act)
    opt = torch.optim.Adam(policy.parameters(), lr=3e-3)
    for _ in range(600):
        idx = torch.randint(0, len(act), (256,), generator=g)
        loss = flow_bc_loss(policy, obs[idx], act[idx])
        opt.zero_grad()
        loss.backward()
        opt.step()
    a = policy.act(torch.zeros(2000, 1), generator=torch.Generator().manual_seed(1))[:, 0]
    left, right = (a < -0.25).float().mean().item(), (a > 0.25).float().mean().item()
    assert 0.35 < left < 0.65 and 0.35 < right < 0.65, (left, right)   # both modes, about half each
    assert (a.abs() < 0.2).float().mean().item() < 0.1                   # few samples between them (MSE: all)
    again = policy.act(torch.zeros(2000, 1), generator=torch.Generator().manual_seed(1))[:, 0]
    assert torch.equal(a, again)
    assert a.min() >= -1 and a.max() <= 1                                # clipped to the action box


def test_the_velocity_net_checks_its_shapes() -> None:
    net = VelocityNet(3, 2, hidden=8, depth=1)
    assert net(torch.zeros(4, 3), torch.zeros(4, 2), torch.rand(4)).shape == (4, 2)
    assert net(torch.zeros(4, 3), torch.zeros(4, 2), 0.5).shape == (4, 2)
    with pytest.raises(ValueError, match="one time per row"):
        net(torch.zeros(4, 3), torch.zeros(4, 2), torch.rand(4, 1))
    with pytest.raises(ValueError, match="a_tau of shape"):
        net(torch.zeros(4, 3), torch.zeros(4, 3), torch.rand(4))
    with pytest.raises(ValueError, match="n_steps >= 1"):
        FlowPolicy(net, loss_fn=lambda *a: None, n_steps=0)
