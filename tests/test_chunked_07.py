"""Action chunks (notebook 07's pieces): the chunk dataset's padding and the receding-horizon executor."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from torch import nn

import course_il  # noqa: F401  (registers the environments)
from course_il.evaluate import evaluate
from course_il.experts.pusht import PushTExpert
from course_il.policies.chunked import ChunkedAgent, chunk_dataset


def test_chunk_dataset_pads_with_the_first_observation_and_the_last_action() -> None:
    obs = np.arange(4, dtype=np.float32)[:, None] * np.array([[1.0, 10.0]], dtype=np.float32)  # (4, 2)
    act = np.arange(4, dtype=np.float32)[:, None] + 100.0  # (4, 1)
    ds = chunk_dataset([(obs, act), (obs[:1], act[:1])], obs_horizon=2, pred_horizon=3)
    x, y = ds.tensors()
    assert x.shape == (5, 4) and y.shape == (5, 3) and len(ds) == 5
    np.testing.assert_array_equal(x[0], [0, 0, 0, 0])  # t = 0: the first observation twice
    np.testing.assert_array_equal(x[2], [1, 10, 2, 20])  # oldest first
    np.testing.assert_array_equal(y[0], [100, 101, 102])
    np.testing.assert_array_equal(y[3], [103, 103, 103])  # past the end: the last action repeated
    np.testing.assert_array_equal(y[4], [100, 100, 100])  # a one-step episode does not borrow from another


class Recorder(nn.Module):
    """A deterministic chunk 'policy' that returns its input's last observation's first entry as every action."""

    def __init__(self, pred_horizon: int) -> None:
        super().__init__()
        self.pred_horizon = pred_horizon
        self.calls: list[np.ndarray] = []

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        self.calls.append(x.numpy().copy())
        step = torch.arange(self.pred_horizon, dtype=torch.float32)[None, :] * 0.01
        return (x[:, -2:-1] + step).repeat_interleave(2, dim=1)  # (B, Tp * 2): action k = obs + 0.01 k


def test_the_executor_replans_every_action_horizon_steps_per_episode() -> None:
    policy = Recorder(pred_horizon=4)
    agent = ChunkedAgent(policy, obs_horizon=3, pred_horizon=4, action_horizon=3)
    agent.reset(0)
    outs = []
    for t in range(7):
        obs = np.array([[0.1 * t, 0.0], [0.5 + 0.1 * t, 0.0]], dtype=np.float32)
        outs.append(agent.act_batch(obs, [0, 1]))
    assert len(policy.calls) == 3  # steps 0, 3, 6: one batched call for both episodes each time
    np.testing.assert_allclose(policy.calls[0][0], [0, 0, 0, 0, 0, 0])  # history padded with the first obs
    np.testing.assert_allclose(policy.calls[1][1], [0.6, 0, 0.7, 0, 0.8, 0], atol=1e-6)  # the last 3, oldest first
    np.testing.assert_allclose([o[0, 0] for o in outs], [0, 0.01, 0.02, 0.3, 0.31, 0.32, 0.6], atol=1e-6)
    # an episode that ends drops out; the others keep their own queues
    agent.act_batch(np.array([[0.9, 0.0]], dtype=np.float32), [1])
    assert len(policy.calls) == 3


def test_bad_horizons_raise() -> None:
    with pytest.raises(ValueError, match="action_horizon"):
        ChunkedAgent(Recorder(4), obs_horizon=1, pred_horizon=4, action_horizon=5)
    with pytest.raises(ValueError, match="obs_horizon"):
        chunk_dataset([(np.zeros((2, 1)), np.zeros((2, 1)))], obs_horizon=0)


class ExpertChunks(nn.Module):
    """The PushT expert's label at the newest observation, repeated over the chunk (an oracle chunk policy)."""

    def __init__(self, pred_horizon: int) -> None:
        super().__init__()
        self.expert = PushTExpert(gym.make("course_il/PushT-v0", obs_type="keypoints"), "short")
        self.pred_horizon = pred_horizon

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        a = self.expert.label(x[:, -18:].numpy())
        return torch.from_numpy(np.tile(a, (1, self.pred_horizon)))


def test_the_expert_run_through_the_executor_with_one_step_chunks_still_succeeds() -> None:
    env = gym.make("course_il/PushT-v0", obs_type="keypoints")
    agent = ChunkedAgent(ExpertChunks(4), obs_horizon=2, pred_horizon=4, action_horizon=1)
    res = evaluate(env, agent, n_episodes=8, seed=50_000)
    assert res.success_rate >= 0.75, res.summary()
