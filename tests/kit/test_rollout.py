"""Rollouts: what a Trajectory holds, seeding, agent protocol, bad actions, real envs."""

from __future__ import annotations


import gymnasium as gym
import numpy as np
import pytest
import torch

import course_il
from course_il.rollout import FnAgent, RandomAgent, Trajectory, episode_seed, resolve_env_id, rollout


class CorridorEnv(gym.Env):
    """A 1-d corridor that follows the kit's info conventions: walk right from
    x0 ~ U(0, 0.2) to the goal at x >= 1 (0.1 per step), falling off at x <= -0.5."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    MODES = ("none", "forward", "backward")
    HORIZON = 30

    def __init__(self, render_mode: str | None = None, discrete: bool = False, drop_info: str | None = None) -> None:
        self.render_mode = render_mode
        self.discrete = discrete
        self.drop_info = drop_info
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.action_space = gym.spaces.Discrete(2) if discrete else gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def _obs(self) -> np.ndarray:
        return np.array([np.clip(self.x, -1, 1), 2 * self.t / self.HORIZON - 1], dtype=np.float32)

    def _info(self, success: bool, end_reason: str | None) -> dict:
        d = self.x - self.x0
        info = {
            "success": success,
            "end_reason": end_reason,
            "mode": "forward" if d > 0.05 else "backward" if d < -0.05 else "none",
            "agent_pos": np.array([self.x, 0.0]),
        }
        info.pop(self.drop_info, None)
        return info

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.x0 = self.x = float(self.np_random.uniform(0.0, 0.2))
        self.t = 0
        return self._obs(), self._info(False, None)

    def step(self, action):
        a = (2.0 * int(action) - 1.0) if self.discrete else float(np.clip(np.asarray(action)[0], -1, 1))
        self.x += 0.1 * a
        self.t += 1
        success, fell = self.x >= 1.0 - 1e-9, self.x <= -0.5 + 1e-9
        terminated = success or fell
        truncated = not terminated and self.t >= self.HORIZON
        end = "goal" if success else "fell" if fell else "time_limit" if truncated else None
        return self._obs(), 1.0 if success else -0.01, terminated, truncated, self._info(success, end)

    def render(self) -> np.ndarray:
        img = np.zeros((8, 16, 3), np.uint8)
        img[:, int(np.clip((self.x + 0.5) / 1.5 * 15, 0, 15))] = 255
        return img

    def draw(self, ax):
        ax.axvline(1.0, color="green")
        ax.set_xlim(-0.6, 1.1)
        ax.set_ylim(-0.5, 0.5)
        return ax


FORWARD = FnAgent(lambda obs: np.array([1.0], np.float32), "forward")
BACKWARD = FnAgent(lambda obs: np.array([-1.0], np.float32), "backward")


class RecordingAgent:
    """Records the calls it gets; goes forward."""

    style = "recorder"

    def __init__(self) -> None:
        self.calls: list[tuple] = []

    def reset(self, seed: int | None = None) -> None:
        self.calls.append(("reset", seed))

    def act(self, obs: np.ndarray) -> np.ndarray:
        self.calls.append(("act", obs.copy()))
        return np.array([1.0], np.float32)


def test_trajectory_holds_the_episode() -> None:
    traj = rollout(CorridorEnv(), FORWARD, seed=3)
    t = len(traj)
    x0 = traj.agent_pos[0, 0]
    assert 0.0 <= x0 <= 0.2
    assert t == int(np.ceil((1.0 - x0) / 0.1 - 1e-9))  # 8 to 10 steps of 0.1
    assert traj.obs.shape == (t, 2) and traj.obs.dtype == np.float32
    assert traj.act.shape == (t, 1) and traj.act.dtype == np.float32
    assert traj.reward.shape == (t,) and traj.agent_pos.shape == (t + 1, 2)
    # obs[i] is what the agent saw before action i: positions line up with agent_pos[:-1]
    np.testing.assert_allclose(traj.obs[:, 0], traj.agent_pos[:-1, 0], atol=1e-6)
    np.testing.assert_allclose(np.diff(traj.agent_pos[:, 0]), 0.1 * traj.act[:, 0], atol=1e-9)
    np.testing.assert_allclose(traj.final_obs[0], min(traj.agent_pos[-1, 0], 1.0), atol=1e-6)
    assert (traj.success, traj.end_reason, traj.mode, traj.seed) == (True, "goal", "forward", 3)
    assert traj.terminated and not traj.truncated
    assert traj.episode_return == pytest.approx(1.0 - 0.01 * (t - 1))
    assert traj.style is None and traj.frames is None


def test_rollout_calls_reset_with_the_episode_seed_before_acting() -> None:
    agent = RecordingAgent()
    traj = rollout(CorridorEnv(), agent, seed=17)
    assert agent.calls[0] == ("reset", 17)
    acts = [c for c in agent.calls[1:] if c[0] == "act"]
    assert len(acts) == len(agent.calls) - 1 == len(traj)
    np.testing.assert_array_equal(np.stack([c[1] for c in acts]), traj.obs)
    assert traj.style == "recorder"  # taken from agent.style
    assert rollout(CorridorEnv(), agent, seed=1, style="other").style == "other"


def test_same_seed_same_trajectory_other_seed_other_start() -> None:
    env = CorridorEnv()
    a, b, c = rollout(env, FORWARD, 5), rollout(env, FORWARD, 5), rollout(env, FORWARD, 6)
    np.testing.assert_array_equal(a.obs, b.obs)
    np.testing.assert_array_equal(a.agent_pos, b.agent_pos)
    assert abs(a.agent_pos[0, 0] - c.agent_pos[0, 0]) > 1e-6


def test_episode_ends_time_limit_fall_and_max_steps() -> None:
    still = FnAgent(lambda obs: np.array([0.0], np.float32))
    traj = rollout(CorridorEnv(), still, seed=0)
    assert (len(traj), traj.end_reason, traj.success, traj.truncated, traj.mode) == (30, "time_limit", False, True, "none")
    fell = rollout(CorridorEnv(), BACKWARD, seed=0)
    assert (fell.end_reason, fell.success, fell.mode) == ("fell", False, "backward")
    short = rollout(CorridorEnv(), FORWARD, seed=0, max_steps=4)
    assert (len(short), short.end_reason, short.terminated, short.truncated) == (4, "max_steps", False, False)
    assert short.agent_pos.shape == (5, 2)
    with pytest.raises(ValueError, match="max_steps"):
        rollout(CorridorEnv(), FORWARD, seed=0, max_steps=0)
    with pytest.raises(ValueError, match="seed must be an integer"):
        rollout(CorridorEnv(), FORWARD, seed=None)


def test_registered_env_time_limit_is_named() -> None:
    # the TimeLimit wrapper of gym.make cuts at max_episode_steps before the env's own horizon
    if "course_il_test/Corridor-v0" not in gym.registry:
        gym.register("course_il_test/Corridor-v0", entry_point=CorridorEnv, max_episode_steps=5)
    traj = rollout(gym.make("course_il_test/Corridor-v0"), FnAgent(lambda o: np.zeros(1, np.float32)), seed=0)
    assert (len(traj), traj.end_reason, traj.truncated) == (5, "time_limit", True)


def test_discrete_actions_are_int64_and_checked() -> None:
    env = CorridorEnv(discrete=True)
    traj = rollout(env, FnAgent(lambda obs: np.int64(1)), seed=2)
    assert traj.act.dtype == np.int64 and traj.act.shape == (len(traj),)
    assert traj.success and np.all(traj.act == 1)
    assert rollout(env, FnAgent(lambda obs: torch.tensor(1)), seed=2).success  # a torch scalar works
    with pytest.raises(ValueError, match="single integers"):
        rollout(env, FnAgent(lambda obs: 0.5), seed=2)
    with pytest.raises(ValueError, match="single integers"):
        rollout(env, FnAgent(lambda obs: np.array([0, 1])), seed=2)


def test_continuous_action_shape_is_checked_with_a_hint() -> None:
    with pytest.raises(ValueError, match=r"shape \(1, 1\).*\(1,\).*batch dimension"):
        rollout(CorridorEnv(), FnAgent(lambda obs: np.ones((1, 1), np.float32)), seed=0)
    traj = rollout(CorridorEnv(), FnAgent(lambda obs: torch.ones(1)), seed=0)  # torch tensors are fine
    assert traj.success and traj.act.dtype == np.float32


def test_not_an_agent_and_missing_info_keys_are_clear() -> None:
    with pytest.raises(TypeError, match="act\\(obs\\).*FnAgent"):
        rollout(CorridorEnv(), lambda obs: 1.0, seed=0)
    for key in ("agent_pos", "mode", "success"):
        with pytest.raises(KeyError, match=key):
            rollout(CorridorEnv(drop_info=key), FORWARD, seed=0)


def test_render_keeps_t_plus_one_frames() -> None:
    traj = rollout(CorridorEnv(render_mode="rgb_array"), FORWARD, seed=0, render=True)
    assert len(traj.frames) == len(traj) + 1
    assert traj.frames[0].shape == (8, 16, 3) and traj.frames[0].dtype == np.uint8
    assert not np.array_equal(traj.frames[0], traj.frames[-1])
    with pytest.raises(ValueError, match="render_mode='rgb_array'"):
        rollout(CorridorEnv(), FORWARD, seed=0, render=True)


def test_random_agent_is_reproducible_and_leaves_the_env_space_alone() -> None:
    env = CorridorEnv()
    a = rollout(env, RandomAgent(env.action_space), seed=4)
    b = rollout(env, RandomAgent(env.action_space), seed=4)
    np.testing.assert_array_equal(a.act, b.act)
    assert np.all(np.abs(a.act) <= 1.0) and a.act.std() > 0.1


def test_episode_seed_is_deterministic_and_batches_do_not_overlap() -> None:
    assert episode_seed(0, 0) == episode_seed(0, 0)
    batch0 = {episode_seed(0, i) for i in range(1000)}
    batch1 = {episode_seed(1, i) for i in range(1000)}
    assert len(batch0) == 1000 and not batch0 & batch1
    assert all(0 <= s < 2**32 for s in batch0)
    for bad in (-1, 1.5, True, "0"):
        with pytest.raises(ValueError, match="seed"):
            episode_seed(bad, 0)


def test_resolve_env_id_accepts_short_names() -> None:
    for name in ("GridWorld", "gridworld", "GridWorld-v0", "course_il/GridWorld-v0"):
        assert resolve_env_id(name) == "course_il/GridWorld-v0"
    assert resolve_env_id("Highway") == "course_il/Highway-v0"
    assert resolve_env_id("CartPole-v1") == "CartPole-v1"  # any registered id
    with pytest.raises(ValueError, match="unknown environment 'Gridwrld'.*GridWorld, ObstacleAvoid, Highway"):
        resolve_env_id("Gridwrld")


@pytest.mark.parametrize("env_id", course_il.ENV_IDS)
def test_expert_rollout_on_each_real_env(env_id: str) -> None:
    from course_il.experts import make_expert, mixes

    env = gym.make(env_id)
    style = mixes(env_id)["one"].styles[0]
    traj = rollout(env, make_expert(env, style), seed=0)
    assert isinstance(traj, Trajectory) and traj.success and isinstance(traj.end_reason, str)
    t, obs_dim = traj.obs.shape
    assert obs_dim == env.observation_space.shape[0] and traj.obs.dtype == np.float32
    if isinstance(env.action_space, gym.spaces.Discrete):
        assert traj.act.shape == (t,) and traj.act.dtype == np.int64
    else:
        assert traj.act.shape == (t, *env.action_space.shape) and traj.act.dtype == np.float32
    assert traj.agent_pos.shape == (t + 1, 2) and np.all(np.isfinite(traj.agent_pos))
    assert traj.style == style and traj.mode in course_il.rollout.env_modes(env)
    # the positions move: a plot of them is a path, not a point
    assert np.linalg.norm(traj.agent_pos[-1] - traj.agent_pos[0]) > 1.0
