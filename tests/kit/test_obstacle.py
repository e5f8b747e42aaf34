"""ObstacleAvoid: the environment's API and rules, its scripted expert, and the calibration
that makes mode averaging catastrophic.

The 200-episode statistics step many envs in lockstep (one batched ``label`` call
per expert and step) and are cached per module, so the slow tests share them.
"""

from __future__ import annotations

import warnings
from collections import Counter
from collections.abc import Callable

import gymnasium as gym
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402

import course_il  # noqa: E402,F401  (registers the environments)
from course_il.envs.obstacle import MAX_STEPS, MODES, N_FORKS, ObstacleAvoidEnv, make_course  # noqa: E402
from course_il.experts import make_expert, mixes  # noqa: E402
from course_il.experts.obstacle import ObstacleAvoidExpert  # noqa: E402
import env_testing  # noqa: E402  (tests/kit/env_testing.py)

ENV_ID = "course_il/ObstacleAvoid-v0"
N_EPISODES = 200
INFO_KEYS = {"success", "end_reason", "agent_pos", "fork_sides", "mode"}


# --- many episodes in lockstep (tests/kit/env_testing.py) ------------------------------------


def run_lockstep(policies: list[Callable[[np.ndarray], np.ndarray]], seeds: list[int]) -> list[dict]:
    """One episode per (policy, seed), all envs stepped together; returns each final info.

    A policy maps obs (B, 3) -> actions (B, 2); episodes whose policies are equal
    (e.g. the same expert's ``label``) are labelled in one call per step.
    """
    return env_testing.run_lockstep(ObstacleAvoidEnv, policies, seeds)


def rollout(env: ObstacleAvoidEnv, policy: Callable[[np.ndarray], np.ndarray], seed: int) -> tuple[list[dict], np.ndarray]:
    """One episode of ``policy`` (obs (3,) -> action (2,)); returns every info and the positions (T+1, 2)."""
    obs, info = env.reset(seed=seed)
    infos = [info]
    while True:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        infos.append(info)
        if terminated or truncated:
            return infos, np.array([i["agent_pos"] for i in infos])


@pytest.fixture(scope="module")
def env() -> ObstacleAvoidEnv:
    return ObstacleAvoidEnv()


@pytest.fixture(scope="module")
def experts(env: ObstacleAvoidEnv) -> dict[str, ObstacleAvoidExpert]:
    return {style: ObstacleAvoidExpert(env, style) for style in ObstacleAvoidExpert.STYLES}


_CACHE: dict[str, list[dict]] = {}


def style_finals(style: str, experts: dict[str, ObstacleAvoidExpert]) -> list[dict]:
    """Final infos of 200 seeded episodes of one deterministic style (left / right)."""
    if style not in _CACHE:
        label = experts[style].label
        _CACHE[style] = run_lockstep([label] * N_EPISODES, list(range(N_EPISODES)))
    return _CACHE[style]


# --- the environment ---------------------------------------------------------------------


@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_check_env_passes_with_warnings_as_errors(render_mode: str | None) -> None:
    env = gym.make(ENV_ID, render_mode=render_mode)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    assert env.spec.max_episode_steps == MAX_STEPS == env.unwrapped.max_steps


def test_spaces_and_reset_info(env: ObstacleAvoidEnv) -> None:
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    assert env.observation_space == gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    obs, info = env.reset(seed=3)
    assert obs.dtype == np.float32 and obs.shape == (3,) and env.observation_space.contains(obs)
    assert set(info) == INFO_KEYS
    assert info["success"] is False and info["end_reason"] is None
    assert info["fork_sides"] == "" and info["mode"] == "none"
    c = env.course
    assert info["agent_pos"][0] == pytest.approx(c.start_x)
    assert abs(info["agent_pos"][1]) <= c.start_noise
    np.testing.assert_allclose(env.obs_to_pos(obs), info["agent_pos"], atol=1e-5)
    assert c.n_forks == N_FORKS and len(c.fork_x) == N_FORKS


def test_reset_draws_the_start_from_the_seed(env: ObstacleAvoidEnv) -> None:
    starts = np.array([env.reset(seed=s)[1]["agent_pos"] for s in range(200)])
    np.testing.assert_allclose(starts[:, 0], env.course.start_x)
    y = starts[:, 1]
    assert np.all(np.abs(y) <= env.course.start_noise)
    assert y.std() == pytest.approx(env.course.start_noise / np.sqrt(3), rel=0.15)  # U(-a, a)
    np.testing.assert_array_equal(env.reset(seed=7)[0], env.reset(seed=7)[0])


def test_two_envs_with_the_same_seed_stay_identical_for_200_steps() -> None:
    a, b = ObstacleAvoidEnv(), ObstacleAvoidEnv()
    # a third env runs into a wall corner first: leftover contact state must not leak into the next episode
    b.reset(seed=99)
    for _ in range(30):
        b.step(np.array([-1.0, 1.0], dtype=np.float32))
    rng = np.random.default_rng(0)
    obs_a, _ = a.reset(seed=11)
    obs_b, _ = b.reset(seed=11)
    np.testing.assert_array_equal(obs_a, obs_b)
    for t in range(200):
        action = rng.uniform(-1, 1, 2).astype(np.float32)
        ra, rb = a.step(action), b.step(action)
        np.testing.assert_array_equal(ra[0], rb[0])
        assert ra[1:4] == rb[1:4]
        np.testing.assert_array_equal(ra[4]["agent_pos"], rb[4]["agent_pos"])
        assert {k: v for k, v in ra[4].items() if k != "agent_pos"} == {k: v for k, v in rb[4].items() if k != "agent_pos"}
        if ra[2] or ra[3]:
            obs_a, _ = a.reset(seed=100 + t)
            obs_b, _ = b.reset(seed=100 + t)


@pytest.mark.parametrize(
    "action, message",
    [
        (np.array([np.nan, 0.0]), "finite"),
        (np.array([0.0, np.inf]), "finite"),
        (np.zeros(3), r"shape \(2,\)"),
        (np.zeros((1, 2)), r"shape \(2,\)"),
        (0.5, r"shape \(2,\)"),
    ],
)
def test_bad_actions_raise_value_error(env: ObstacleAvoidEnv, action: np.ndarray, message: str) -> None:
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(action)


def test_out_of_range_actions_are_clipped() -> None:
    env_testing.assert_clipped(ObstacleAvoidEnv, np.array([7.0, -3.0]), np.array([1.0, -1.0]))


def test_step_outside_an_episode_raises() -> None:
    env = ObstacleAvoidEnv()
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(np.zeros(2))
    env.reset(seed=0)
    infos, _ = rollout(env, lambda obs: np.array([1.0, 0.0]), seed=0)  # straight into the first obstacle
    assert infos[-1]["end_reason"] == "collision"
    with pytest.raises(RuntimeError, match="after the episode ended"):
        env.step(np.zeros(2))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"n_forks": 0}, "n_forks"),
        ({"n_forks": 2.5}, "n_forks"),
        ({"start_noise": 0.5}, "start_noise"),
        ({"action_noise": -0.1}, "action_noise"),
        ({"max_steps": 0}, "max_steps"),
        ({"render_mode": "human"}, "render_mode"),
    ],
)
def test_bad_constructor_arguments_raise(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ObstacleAvoidEnv(**kwargs)


def test_reset_options_and_render_follow_the_kit_conventions() -> None:
    env = ObstacleAvoidEnv()
    obs, info = env.reset(seed=0, options={"start_y": 0.2})
    assert info["agent_pos"][1] == 0.2 and np.array_equal(obs, env.pos_to_obs(info["agent_pos"]))
    assert env.reset(seed=0, options={"start_y": None})[1]["agent_pos"][1] == env.reset(seed=0)[1]["agent_pos"][1]
    with pytest.raises(ValueError, match="unknown option.*'start_x'.*accepted keys: 'start_y'"):
        env.reset(seed=0, options={"start_x": 1.0})
    with pytest.raises(ValueError, match="start_y"):
        env.reset(seed=0, options={"start_y": 0.5})
    with pytest.raises(ValueError, match="dict"):
        env.reset(seed=0, options=[("start_y", 0.0)])
    # render without a render mode: Gymnasium's warning, once, and None
    env_testing.assert_render_conventions(env, lambda: ObstacleAvoidEnv(render_mode="rgb_array"), "before reset")
    assert ObstacleAvoidEnv.MODES == MODES and "goal" in ObstacleAvoidEnv.END_REASONS
    for made in (ENV_ID, "ObstacleAvoid", env, gym.make(ENV_ID)):
        assert isinstance(make_expert(made, "left"), ObstacleAvoidExpert)


def test_make_course_rejects_an_inconsistent_layout() -> None:
    with pytest.raises(ValueError, match="channel"):
        make_course(3, channel_half_width=0.2)
    with pytest.raises(ValueError, match="opening"):
        make_course(3, opening=1.5)


def test_100k_random_steps_stay_finite_and_in_the_box() -> None:
    env = ObstacleAvoidEnv()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.5, 1.5, (100_000, 2)).astype(np.float32)
    obs = np.empty((100_000, 3), dtype=np.float32)
    pos = np.empty((100_000, 2))
    rewards = np.empty(100_000)
    ends: Counter = Counter()
    env.reset(seed=0)
    for t, action in enumerate(actions):
        obs[t], rewards[t], terminated, truncated, info = env.step(action)
        pos[t] = info["agent_pos"]
        if terminated or truncated:
            ends[info["end_reason"]] += 1
            env.reset(seed=t)
    assert np.isfinite(obs).all() and np.isfinite(pos).all() and np.isfinite(rewards).all()
    assert obs.min() >= -1.0 and obs.max() <= 1.0
    c = env.course
    # the walls hold: the agent never leaves the corridor (up to the contact solver's give, < 0.07)
    assert np.all(np.abs(pos[:, 1]) <= c.half_width_at(pos[:, 0]) - c.agent_radius + 0.07)
    assert pos[:, 0].min() > 0.0 and pos[:, 0].max() < c.length
    assert set(ends) <= {"collision", "time_limit", "goal"} and sum(ends.values()) > 0


def test_driving_straight_hits_the_first_obstacle(env: ObstacleAvoidEnv) -> None:
    infos, pos = rollout(env, lambda obs: np.array([1.0, 0.0]), seed=4)
    last = infos[-1]
    assert last["end_reason"] == "collision" and last["success"] is False and last["fork_sides"] == ""
    c = env.course
    gap = np.hypot(pos[-1, 0] - c.fork_x[0], pos[-1, 1]) - (c.obstacle_radius + c.agent_radius)
    assert -0.1 < gap <= 0.01  # stopped at contact, not inside the obstacle
    assert all(i["end_reason"] is None for i in infos[:-1])


def test_standing_still_truncates_at_the_horizon() -> None:
    env = ObstacleAvoidEnv(max_steps=25)
    infos, _ = rollout(env, lambda obs: np.zeros(2, dtype=np.float32), seed=0)
    assert len(infos) == 26
    assert infos[-1]["end_reason"] == "time_limit" and infos[-1]["success"] is False


def test_reward_is_progress_and_sums_to_about_one_on_success(env: ObstacleAvoidEnv, experts) -> None:
    obs, _ = env.reset(seed=5)
    total, steps = 0.0, 0
    while True:
        obs, reward, terminated, truncated, info = env.step(experts["left"].act(obs))
        total += reward
        steps += 1
        if terminated or truncated:
            break
    assert info["success"] is True and info["end_reason"] == "goal" and terminated and not truncated
    assert total == pytest.approx(1.0, abs=0.02)
    assert 300 < steps < env.max_steps


def test_fork_sides_and_mode_follow_the_agent_for_any_policy(env: ObstacleAvoidEnv, experts) -> None:
    # hand over between experts mid-course: the env reports what the agent did, not who acted
    handover_x = env.course.chamber_x[2]

    def policy(obs: np.ndarray) -> np.ndarray:
        x = env.obs_to_pos(obs)[0]
        return experts["left" if x < handover_x else "right"].act(obs)

    infos, _ = rollout(env, policy, seed=2)
    assert infos[-1]["success"] is True
    assert infos[-1]["fork_sides"] == "LL" + "R" * (N_FORKS - 2)
    seen = [(i["fork_sides"], i["mode"]) for i in infos]
    assert ("", "none") in seen and ("L", "left") in seen and ("LL", "left") in seen and ("LLR", "mixed") in seen
    assert all(m in MODES for _, m in seen)


def test_pos_to_obs_round_trip_and_phase(env: ObstacleAvoidEnv) -> None:
    c = env.course
    rng = np.random.default_rng(1)
    pos = np.stack([rng.uniform(0.3, c.length - 0.3, 500), rng.uniform(-1.5, 1.5, 500)], axis=-1)
    obs = env.pos_to_obs(pos)
    assert obs.shape == (500, 3) and obs.dtype == np.float32
    np.testing.assert_allclose(env.obs_to_pos(obs), pos, atol=1e-4)
    at_forks = env.pos_to_obs(np.array([[x, 0.0] for x in c.fork_x]))
    np.testing.assert_allclose(at_forks[:, 2], 0.0, atol=1e-6)  # phase 0 level with each obstacle
    with pytest.raises(ValueError, match=r"\(3,\)"):
        env.obs_to_pos(np.zeros(2))


def test_render_is_an_rgb_image_and_shows_the_agent() -> None:
    env = ObstacleAvoidEnv(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[1] > 5 * frame.shape[0]  # a long course
    env.step(np.array([1.0, 0.0]))
    moved = env.render()
    assert np.any(frame != moved)
    agent_blue = np.all(moved == (40, 90, 200), axis=-1).sum()
    r_px = env.course.agent_radius * env._PX_PER_UNIT
    assert agent_blue == pytest.approx(np.pi * r_px**2, rel=0.3)
    obstacle_red = np.all(frame == (210, 60, 50), axis=-1).sum()
    R_px = env.course.obstacle_radius * env._PX_PER_UNIT
    assert obstacle_red == pytest.approx(N_FORKS * np.pi * R_px**2, rel=0.1)


def test_draw_uses_world_units(env: ObstacleAvoidEnv) -> None:
    fig, ax = plt.subplots()
    env.reset(seed=0)
    env.draw(ax, agent=True)
    c = env.course
    assert ax.get_xlim()[0] < 0 < c.goal_x < c.length < ax.get_xlim()[1]
    assert ax.get_ylim()[0] <= -c.half_height and ax.get_ylim()[1] >= c.half_height
    circles = [p for p in ax.patches if type(p).__name__ == "Circle"]
    assert sorted(round(p.center[0], 6) for p in circles if p.radius == c.obstacle_radius) == [round(x, 6) for x in c.fork_x]
    plt.close(fig)


# --- the expert --------------------------------------------------------------------------


def test_expert_interface_and_mixes() -> None:
    assert ObstacleAvoidExpert.STYLES == ("left", "right", "coin")
    assert ObstacleAvoidExpert.MIXES["one"] == {"left": 1.0}
    assert ObstacleAvoidExpert.MIXES["many"] == {"left": 0.5, "right": 0.5}
    assert set(mixes(ENV_ID)) >= {"one", "many"}
    expert = make_expert(ENV_ID, "right")
    assert isinstance(expert, ObstacleAvoidExpert) and expert.style == "right" and expert.fork_sides == "R" * N_FORKS
    with pytest.raises(ValueError, match="style"):
        ObstacleAvoidExpert(ObstacleAvoidEnv(), "up")
    with pytest.raises(TypeError, match="ObstacleAvoidEnv"):
        ObstacleAvoidExpert(gym.make("course_il/GridWorld-v0"), "left")


def test_label_batched_equals_label_per_row(env: ObstacleAvoidEnv, experts) -> None:
    rng = np.random.default_rng(2)
    c = env.course
    pos = np.stack([rng.uniform(0.3, c.length - 0.3, 256), rng.uniform(-1.7, 1.7, 256)], axis=-1)
    obs = env.pos_to_obs(pos)
    experts["coin"].reset(3)
    for style, expert in experts.items():
        batch = expert.label(obs)
        assert batch.shape == (256, 2) and batch.dtype == np.float32
        assert np.all(np.abs(batch) <= 1.0)
        rows = np.stack([expert.label(o) for o in obs])
        np.testing.assert_allclose(batch, rows, atol=1e-6, err_msg=style)
        np.testing.assert_array_equal(expert.act(obs[0]), rows[0])


def test_label_rejects_bad_observations(experts) -> None:
    for bad, msg in [(np.zeros(2), r"\(3,\)"), (np.zeros((2, 2, 3)), r"\(3,\)"), (np.array([0.0, np.nan, 0.0]), "finite")]:
        with pytest.raises(ValueError, match=msg):
            experts["left"].label(bad)


def test_left_and_right_labels_are_mirror_images(env: ObstacleAvoidEnv, experts) -> None:
    rng = np.random.default_rng(4)
    c = env.course
    pos = np.stack([rng.uniform(0.3, c.length - 0.3, 300), rng.uniform(-1.7, 1.7, 300)], axis=-1)
    left = experts["left"].label(env.pos_to_obs(pos))
    right = experts["right"].label(env.pos_to_obs(pos * [1, -1]))
    np.testing.assert_allclose(left, right * [1, -1], atol=1e-5)


def test_expert_labels_the_side_it_takes(env: ObstacleAvoidEnv, experts) -> None:
    c = env.course
    # just out of the channel, on the centre line: the styles disagree, their mean goes straight on
    obs = env.pos_to_obs(np.array([c.fork_x[1] - c.exit_distance + 0.4, 0.0]))
    left, right = experts["left"].label(obs), experts["right"].label(obs)
    assert left[1] > 0.3 and right[1] < -0.3 and left[0] == pytest.approx(right[0])
    assert abs(0.5 * (left[1] + right[1])) < 1e-6
    # level with an obstacle, well on the right: the left expert keeps right rather than cut through
    beside = env.pos_to_obs(np.array([c.fork_x[1], -1.4]))
    assert experts["left"].label(beside)[1] <= 0.05


def test_coin_expert_fork_sides_match_its_coins(env: ObstacleAvoidEnv, experts) -> None:
    coin = experts["coin"]
    drawn = set()
    for seed in range(12):
        coin.reset(seed)
        expected = coin.fork_sides
        drawn.add(expected)
        infos, _ = rollout(env, coin.act, seed=seed)
        last = infos[-1]
        assert last["success"] is True, (seed, last)
        assert last["fork_sides"] == expected
        assert last["mode"] == ("left" if set(expected) == {"L"} else "right" if set(expected) == {"R"} else "mixed")
    assert len(drawn) >= 8  # the coins differ between episodes
    coin.reset(5)
    first = coin.fork_sides
    coin.reset(5)
    assert coin.fork_sides == first  # and are seeded


def test_each_style_succeeds_on_a_few_seeds(experts) -> None:
    left, right = experts["left"].label, experts["right"].label
    finals = run_lockstep([left] * 10 + [right] * 10, list(range(20)))
    assert all(f["success"] for f in finals)
    assert [f["mode"] for f in finals] == ["left"] * 10 + ["right"] * 10


@pytest.mark.slow
@pytest.mark.parametrize("style", ["left", "right"])
def test_each_style_succeeds_in_99_percent_of_200_episodes(style: str, experts) -> None:
    finals = style_finals(style, experts)
    rate = np.mean([f["success"] for f in finals])
    assert rate >= 0.99, Counter(f["end_reason"] for f in finals)
    assert Counter(f["mode"] for f in finals)[style] == sum(f["success"] for f in finals)


@pytest.mark.slow
def test_coin_style_succeeds_in_99_percent_of_200_episodes(env: ObstacleAvoidEnv) -> None:
    coins = [ObstacleAvoidExpert(env, "coin") for _ in range(N_EPISODES)]
    for seed, coin in enumerate(coins):
        coin.reset(seed)
    # episodes whose coins agree share one labeller, so each step needs one label call per pattern
    label_of = {c.fork_sides: c.label for c in coins}
    finals = run_lockstep([label_of[c.fork_sides] for c in coins], list(range(N_EPISODES)))
    assert np.mean([f["success"] for f in finals]) >= 0.99, Counter(f["end_reason"] for f in finals)
    assert all(f["fork_sides"] == c.fork_sides for f, c in zip(finals, coins) if f["success"])
    assert len(label_of) >= 20  # many different coin patterns were drawn


def test_averaged_expert_collides_in_90_percent_of_200_episodes(experts) -> None:
    left, right = experts["left"].label, experts["right"].label

    def averaged(obs: np.ndarray) -> np.ndarray:
        return 0.5 * (left(obs) + right(obs))

    finals = run_lockstep([averaged] * N_EPISODES, list(range(N_EPISODES)))
    ends = Counter(f["end_reason"] for f in finals)
    assert ends["collision"] / N_EPISODES >= 0.9, ends
    assert all(f["fork_sides"] == "" for f in finals if f["end_reason"] == "collision")  # at the first fork


@pytest.mark.slow
def test_demonstrator_mixes_give_the_expected_modes(experts) -> None:
    for mix, want in [("many", {"left": (0.4, 0.6), "right": (0.4, 0.6)}), ("one", {"left": (1.0, 1.0)})]:
        demonstrators = mixes(ENV_ID)[mix]
        rng = np.random.default_rng(0)
        styles = [demonstrators.draw(rng) for _ in range(N_EPISODES)]
        # episode i of style s is the cached seed-i episode of that style (the styles are deterministic)
        finals = [style_finals(style, experts)[i] for i, style in enumerate(styles)]
        assert all(f["success"] for f in finals)
        modes = Counter(f["mode"] for f in finals)
        assert set(modes) == set(want), (mix, modes)
        for mode, (lo, hi) in want.items():
            assert lo <= modes[mode] / N_EPISODES <= hi, (mix, modes)


# --- the calibration: MSE behavior cloning -----------------------------------------------


@pytest.mark.slow
def test_mse_behavior_cloning_succeeds_on_one_demonstrator_and_fails_on_many() -> None:
    """The geometry's purpose (claim C1, one training seed): the fast recipe, two datasets, the kit's loop."""
    from course_il.recipe import FAST

    assert env_testing.mse_bc_success(ENV_ID, "one", FAST, n_episodes=30) >= 0.9
    assert env_testing.mse_bc_success(ENV_ID, "many", FAST, n_episodes=30) <= 0.3
