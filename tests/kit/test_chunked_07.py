"""Action chunks (notebook 07's pieces, plugged into the kit): the chunk dataset and the receding-horizon executor.

The answers live in ``solutions/07_pusht.ipynb``; ``course_il.policies.chunked`` takes them as plug-ins,
so these tests load them from there (skipped in a copy without ``solutions/``).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

import course_il  # noqa: F401  (registers the environments)
from course_il.evaluate import evaluate
from course_il.exercises import load
from course_il.experts.pusht import PushTExpert
from course_il.policies.chunked import PUSHT_FAST, PUSHT_FULL, ChunkedAgent, PushTRecipe, chunk_dataset
from course_il.pusht_heads import make_env
from wrong.build import ROOT

pytestmark = pytest.mark.requires_solutions("07_pusht")


@pytest.fixture(scope="module")
def ex():
    return load(ROOT / "solutions" / "07_pusht.ipynb", ["chunk_demos", "receding_horizon_step"])


def test_chunk_dataset_pads_with_the_first_observation_and_the_last_action(ex) -> None:
    obs = np.arange(4, dtype=np.float32)[:, None] * np.array([[1.0, 10.0]], dtype=np.float32)  # (4, 2)
    act = np.arange(4, dtype=np.float32)[:, None] + 100.0  # (4, 1)
    ds = chunk_dataset([(obs, act), (obs[:1], act[:1])], obs_horizon=2, pred_horizon=3, chunk_fn=ex.chunk_demos)
    x, y = ds.tensors()
    assert x.shape == (5, 4) and y.shape == (5, 3) and len(ds) == 5
    np.testing.assert_array_equal(x[0], [0, 0, 0, 0])  # t = 0: the first observation twice
    np.testing.assert_array_equal(x[2], [1, 10, 2, 20])  # oldest first
    np.testing.assert_array_equal(y[0], [100, 101, 102])
    np.testing.assert_array_equal(y[3], [103, 103, 103])  # past the end: the last action repeated
    np.testing.assert_array_equal(y[4], [100, 100, 100])  # a one-step episode does not borrow from another


def test_chunk_dataset_of_a_dataset_equals_that_of_its_episodes(ex) -> None:
    from course_il.pusht_heads import collect

    demos = collect(PUSHT_FAST.replace(n_demos=4), seed=3)
    a = chunk_dataset(demos, 2, 4, chunk_fn=ex.chunk_demos)
    b = chunk_dataset([demos.episode(i) for i in range(demos.n_episodes)], 2, 4, chunk_fn=ex.chunk_demos)
    assert torch.equal(a.obs, b.obs) and torch.equal(a.act, b.act) and a.obs.shape == (len(demos), 36)


class Recorder(nn.Module):
    """A deterministic chunk 'policy': action k of a chunk is the newest observation's first entry + 0.01 k."""

    def __init__(self, pred_horizon: int) -> None:
        super().__init__()
        self.pred_horizon = pred_horizon
        self.out_dim = 2 * pred_horizon
        self.calls: list[np.ndarray] = []

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        self.calls.append(x.numpy().copy())
        step = torch.arange(self.pred_horizon, dtype=torch.float32)[None, :] * 0.01
        return (x[:, -2:-1] + step).repeat_interleave(2, dim=1)  # (B, Tp * 2)


def test_the_executor_replans_every_action_horizon_steps_per_episode(ex) -> None:
    policy = Recorder(pred_horizon=4)
    agent = ChunkedAgent(policy, obs_horizon=3, pred_horizon=4, action_horizon=3, step_fn=ex.receding_horizon_step)
    agent.reset(0)
    outs = []
    for t in range(7):
        obs = np.array([[0.1 * t, 0.0], [0.5 + 0.1 * t, 0.0]], dtype=np.float32)
        outs.append(agent.act_batch(obs, [0, 1]))
    assert len(policy.calls) == 3 and agent.n_plans == 6  # steps 0, 3, 6: one batched call for both episodes
    np.testing.assert_allclose(policy.calls[0][0], [0, 0, 0, 0, 0, 0])  # history padded with the first obs
    np.testing.assert_allclose(policy.calls[1][1], [0.6, 0, 0.7, 0, 0.8, 0], atol=1e-6)  # the last 3, oldest first
    np.testing.assert_allclose([o[0, 0] for o in outs], [0, 0.01, 0.02, 0.3, 0.31, 0.32, 0.6], atol=1e-6)
    # an episode that ends drops out; the others keep their own plans
    agent.act_batch(np.array([[0.9, 0.0]], dtype=np.float32), [1])
    assert len(policy.calls) == 3
    agent.reset(0)  # a reset forgets every episode: the next step plans afresh
    agent.act_batch(np.array([[0.2, 0.0]], dtype=np.float32), [1])
    np.testing.assert_allclose(policy.calls[-1][0], [0.2, 0, 0.2, 0, 0.2, 0], atol=1e-6)


def test_bad_horizons_and_missing_plug_ins_raise(ex) -> None:
    with pytest.raises(ValueError, match="action_horizon"):
        ChunkedAgent(Recorder(4), obs_horizon=1, pred_horizon=4, action_horizon=5, step_fn=ex.receding_horizon_step)
    with pytest.raises(ValueError, match="obs_horizon"):
        chunk_dataset([(np.zeros((2, 1)), np.zeros((2, 1)))], obs_horizon=0, chunk_fn=ex.chunk_demos)
    with pytest.raises(TypeError, match="step_fn"):
        ChunkedAgent(Recorder(4), 1, 4, 2, step_fn=None)
    with pytest.raises(ValueError, match="act_dim"):
        ChunkedAgent(nn.Identity(), 1, 4, 2, step_fn=ex.receding_horizon_step)


def test_the_recipe_validates_and_describes_itself() -> None:
    assert PUSHT_FULL.chunk == (2, 8, 4) and PUSHT_FULL.demos == "many" and len(PUSHT_FULL.train_seeds) >= 5
    with pytest.raises(ValueError, match="action_horizon"):
        PUSHT_FULL.replace(action_horizon=9)
    with pytest.raises(ValueError, match="demos"):
        PushTRecipe(demos="left")
    assert "chunks (To, Tp, Ta) = (2, 8, 4)" in PUSHT_FULL.describe()


@pytest.mark.parametrize("hidden", [0, -1, True, 128.0, "128"])
def test_the_recipe_rejects_a_bad_diffusion_width(hidden) -> None:
    with pytest.raises(ValueError, match="PushTRecipe.diffusion_hidden must be"):
        PushTRecipe(diffusion_hidden=hidden)


def test_the_recipe_takes_a_diffusion_width_and_names_it_only_when_set() -> None:
    assert PushTRecipe(diffusion_hidden=None).diffusion_hidden is None
    assert PushTRecipe(diffusion_hidden=128).diffusion_hidden == 128
    # every profile keeps the diffusion head as wide as the others (3 x 128 missed C8 on fresh seeds)
    assert PUSHT_FULL.diffusion_hidden is None and "eps-MLP" not in PUSHT_FULL.describe()
    assert "eps-MLP 3x128" in PUSHT_FULL.replace(diffusion_hidden=128).describe()


@pytest.mark.requires_solutions("04_diffusion")
@pytest.mark.parametrize("head", ["diffusion", "diffusion, chunks"])
@pytest.mark.parametrize("width", [None, 24])
def test_the_diffusion_heads_eps_mlp_is_diffusion_hidden_wide(ex, head, width) -> None:
    from course_il.pusht_heads import train_head

    diffusion = load(ROOT / "solutions" / "04_diffusion.ipynb",
                     ["cosine_beta_schedule", "diffusion_loss", "ddpm_sample", "ddim_sample"])
    r = PUSHT_FAST.replace(n_steps=1, batch_size=4, hidden=20, depth=2, diffusion_hidden=width, T=5, ddim_steps=2,
                           chunk_net="mlp")
    rng = np.random.default_rng(0)
    episodes = [(rng.standard_normal((6, 18)).astype(np.float32), rng.uniform(-1, 1, (6, 2)).astype(np.float32))]
    policy, *_ = train_head(head, episodes, r, seed=0, chunks=ex, diffusion=diffusion)
    widths = {m.out_features for m in policy.eps_net.net if isinstance(m, nn.Linear)}
    assert widths == {width or r.hidden, policy.eps_net.act_dim}


@pytest.mark.requires_solutions("04_diffusion")
def test_the_chunked_heads_denoise_with_the_recipes_unet() -> None:
    from course_il.policies.flow import TimeScaled
    from course_il.policies.unet import ChunkUNet
    from course_il.pusht_heads import train_head

    chunks = load(ROOT / "solutions" / "07_pusht.ipynb")
    diffusion = load(ROOT / "solutions" / "04_diffusion.ipynb",
                     ["cosine_beta_schedule", "diffusion_loss", "ddpm_sample", "ddim_sample"])
    r = PUSHT_FAST.replace(batch_size=4, T=5, ddim_steps=2, unet_channels=(8, 16), chunk_steps=3, chunk_warmup=1)
    rng = np.random.default_rng(0)
    episodes = [(rng.standard_normal((6, 18)).astype(np.float32), rng.uniform(-1, 1, (6, 2)).astype(np.float32))]
    policy, agent, losses, _ = train_head("diffusion, chunks", episodes, r, seed=0, chunks=chunks, diffusion=diffusion)
    assert isinstance(policy.eps_net, ChunkUNet) and len(losses) == r.chunk_steps
    assert [level[0].conv1[0].out_channels for level in policy.eps_net.down] == [8, 16]
    assert agent.act_batch(episodes[0][0][:3]).shape == (3, 2)
    flow, _, flow_losses, _ = train_head("flow matching, chunks", episodes, r, seed=0, chunks=chunks, flow=chunks)
    assert isinstance(flow.v_net, TimeScaled) and isinstance(flow.v_net.net, ChunkUNet) and len(flow_losses) == 3
    with pytest.raises(ValueError, match="needs flow="):
        train_head("flow matching, chunks", episodes, r, seed=0, chunks=chunks)
    # the same seed trains the same U-Net
    again, *_ = train_head("diffusion, chunks", episodes, r, seed=0, chunks=chunks, diffusion=diffusion)
    assert all(torch.equal(a, b) for a, b in zip(policy.state_dict().values(), again.state_dict().values()))


def test_the_mixture_on_chunks_keeps_the_k_of_least_held_out_nll() -> None:
    from course_il.data import Dataset
    from course_il.policies.gmm import GMMPolicy
    from course_il.pusht_heads import select_components, train_head

    chunks = load(ROOT / "solutions" / "07_pusht.ipynb")
    gmm = load(ROOT / "solutions" / "02_gaussian_mixtures.ipynb", ["gmm_log_prob", "gmm_sample"])
    bc = load(ROOT / "solutions" / "01_behavior_cloning.ipynb", ["mse_bc_loss"])
    r = PUSHT_FAST.replace(batch_size=8, n_steps=20, hidden=16, chunk_components=(1, 3))
    rng = np.random.default_rng(0)
    episodes = [(rng.standard_normal((5, 18)).astype(np.float32), rng.uniform(-1, 1, (5, 2)).astype(np.float32))
                for _ in range(20)]
    demos = Dataset(np.concatenate([o for o, _ in episodes]), np.concatenate([a for _, a in episodes]),
                    np.cumsum([len(a) for _, a in episodes]), {"env_id": "course_il/PushT-v0"})
    policy, selection = select_components(demos, r, seed=0, chunks=chunks, gmm=gmm)
    assert set(selection["val_nll"]) == {1, 3} and isinstance(policy, GMMPolicy)
    assert selection["K"] == min(selection["val_nll"], key=selection["val_nll"].get) == policy.n_components
    policy2, agent, losses, _ = train_head("GMM, chunks", demos, r, seed=0, chunks=chunks, gmm=gmm)
    assert policy2.selection == selection and len(losses) == 1
    # the winner is trained again on every demonstration: the same weights as K fixed to it
    fixed, one = select_components(demos, r.replace(chunk_components=(selection["K"],)), seed=0, chunks=chunks, gmm=gmm)
    assert one == {"K": selection["K"], "val_nll": {}}
    assert all(torch.equal(a, b) for a, b in zip(policy.state_dict().values(), fixed.state_dict().values()))
    assert agent.act_batch(episodes[0][0][:3]).shape == (3, 2) and agent.pred_horizon == r.pred_horizon
    mse, agent, losses, _ = train_head("MSE, chunks", demos, r, seed=0, chunks=chunks, mse_loss=bc.mse_bc_loss)
    assert mse(torch.zeros(1, r.obs_horizon * 18)).shape == (1, r.pred_horizon * 2) and len(losses) == r.n_steps
    with pytest.raises(ValueError, match="at least 10 demonstrations"):
        select_components(demos.subset(range(5)), r, seed=0, chunks=chunks, gmm=gmm)
    select_components(demos.subset(range(5)), r.replace(chunk_components=(2,)), seed=0, chunks=chunks, gmm=gmm)


@pytest.mark.parametrize("change, message", [
    ({"chunk_net": "cnn"}, "chunk_net"),
    ({"unet_channels": ()}, "unet_channels"),
    ({"unet_channels": (32, 0)}, "unet_channels"),
    ({"unet_channels": (8, 16, 32, 64, 128)}, "at most 4 levels for pred_horizon = 8"),
    ({"chunk_steps": 0}, "chunk_steps"),
    ({"chunk_warmup": 4000}, "chunk_warmup"),
    ({"chunk_ema": 1.0}, "chunk_ema"),
    ({"chunk_lr": 0}, "chunk_lr"),
    ({"first_seed_only": ("diffusion, chunks",)}, "the claim's head"),
    ({"chunk_components": ()}, "chunk_components"),
    ({"chunk_components": (2, 0)}, "chunk_components"),
    ({"one_demo_heads": ("LSTM",)}, "one_demo_heads"),
])
def test_the_recipe_rejects_a_bad_chunk_network(change, message) -> None:
    with pytest.raises(ValueError, match=message):
        PUSHT_FULL.replace(**change)
    assert "U-Net 32/64 (4000 steps" in PUSHT_FULL.describe()
    assert "MLP over the flattened chunk" in PUSHT_FULL.replace(chunk_net="mlp").describe()


class ExpertChunks(nn.Module):
    """The PushT expert's label at the newest observation, repeated over the chunk (an oracle chunk policy)."""

    def __init__(self, pred_horizon: int) -> None:
        super().__init__()
        self.expert = PushTExpert(make_env(), "short")
        self.pred_horizon = pred_horizon
        self.out_dim = 2 * pred_horizon

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        a = self.expert.label(x[:, -18:].numpy())
        return torch.from_numpy(np.tile(a, (1, self.pred_horizon)))


def test_the_expert_run_through_the_executor_with_one_step_chunks_still_succeeds(ex) -> None:
    agent = ChunkedAgent(ExpertChunks(4), obs_horizon=2, pred_horizon=4, action_horizon=1,
                         step_fn=ex.receding_horizon_step)
    res = evaluate(make_env(), agent, n_episodes=8, seed=50_000)
    assert res.success_rate >= 0.75, res.summary()
