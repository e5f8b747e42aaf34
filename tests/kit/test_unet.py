"""The chunk U-Net (``course_il.policies.unet``): shapes, conditioning, and a place in the diffusion head."""

from __future__ import annotations

import pytest
import torch

from course_il.policies.unet import ChunkUNet


def _net(**kw) -> ChunkUNet:
    torch.manual_seed(0)
    return ChunkUNet(obs_dim=36, act_dim=16, horizon=8, channels=(16, 32, 64), **kw)


def test_a_flat_chunk_in_a_flat_chunk_out() -> None:
    net = _net()
    obs, x, t = torch.randn(5, 36), torch.randn(5, 16), torch.randint(0, 100, (5,))
    out = net(obs, x, t)
    assert out.shape == (5, 16) and torch.isfinite(out).all()
    assert net(obs, x, 7).shape == (5, 16)  # one timestep for the whole batch, as the samplers pass it
    out.sum().backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in net.parameters())


def test_the_timestep_and_the_observation_change_the_prediction() -> None:
    net = _net().eval()
    obs, x = torch.randn(4, 36), torch.randn(4, 16)
    with torch.no_grad():
        base = net(obs, x, torch.full((4,), 3))
        assert not torch.allclose(base, net(obs, x, torch.full((4,), 80)), atol=1e-4)  # FiLM: the timestep
        assert not torch.allclose(base, net(obs + 1.0, x, torch.full((4,), 3)), atol=1e-4)  # and the history


def test_each_step_of_the_chunk_reaches_the_others_through_the_convolutions() -> None:
    net = _net().eval()
    obs, x, t = torch.randn(1, 36), torch.zeros(1, 16, requires_grad=True), torch.tensor([10])
    out = net(obs, x, t).reshape(8, 2)
    out[0, 0].backward()  # the first step's first action dimension ...
    moved = x.grad.reshape(8, 2).abs().sum(1)
    assert (moved > 0).sum() >= 4  # ... depends on the noisy actions of other steps of the chunk too


def test_rows_are_independent() -> None:
    net = _net().eval()
    obs, x, t = torch.randn(6, 36), torch.randn(6, 16), torch.randint(0, 100, (6,))
    with torch.no_grad():
        whole = net(obs, x, t)
        parts = torch.cat([net(obs[i:i + 1], x[i:i + 1], t[i:i + 1]) for i in range(6)])
    assert torch.allclose(whole, parts, atol=1e-5)  # GroupNorm normalises per row, never across the batch


@pytest.mark.parametrize("kw, says", [
    (dict(act_dim=15, horizon=8), "not a whole number of actions"),
    (dict(act_dim=12, horizon=6), "cannot be halved 2 times"),
    (dict(act_dim=16, horizon=8, kernel=4), "kernel must be odd"),
    (dict(act_dim=16, horizon=8, channels=(16, 0)), "positive sizes"),
])
def test_bad_sizes_say_what_to_change(kw: dict, says: str) -> None:
    with pytest.raises(ValueError, match=says):
        ChunkUNet(obs_dim=36, **kw)


def test_wrong_inputs_say_the_shapes_expected() -> None:
    net = _net()
    with pytest.raises(ValueError, match=r"x_t of shape \(2, 16\)"):
        net(torch.randn(2, 36), torch.randn(2, 8, 2), torch.zeros(2, dtype=torch.long))
    with pytest.raises(ValueError, match=r"obs of shape \(B, 36\)"):
        net(torch.randn(2, 18), torch.randn(2, 16), torch.zeros(2, dtype=torch.long))


def test_it_denoises_inside_the_diffusion_head() -> None:
    """The U-Net has the ε-network's interface, so the kit's DiffusionPolicy trains and samples with it."""
    from pathlib import Path

    from course_il.exercises import load
    from course_il.policies.diffusion import DiffusionPolicy

    root = Path(__file__).resolve().parents[2]
    if not (root / "solutions" / "04_diffusion.ipynb").exists():
        pytest.skip("needs solutions/04_diffusion.ipynb")
    ex = load(root / "solutions" / "04_diffusion.ipynb")
    policy = DiffusionPolicy(_net(), ex.cosine_beta_schedule(20), loss_fn=ex.diffusion_loss,
                             ddpm_sample=ex.ddpm_sample, ddim_sample=ex.ddim_sample, seed=0)
    obs, act = torch.randn(32, 36), torch.rand(32, 16) * 2 - 1
    policy.normalize_to(act)
    loss = policy.loss(obs, act)
    loss.backward()
    assert loss.ndim == 0 and torch.isfinite(loss)
    a = policy.act(obs[:3], generator=torch.Generator().manual_seed(0), sampler="ddim", n_steps=5)
    assert a.shape == (3, 16) and (a.abs() <= 1).all()
