"""Highway: the environment's API and rules, its scripted drivers, and the moment of choice.

The 200-episode statistics run every style in lockstep (one batched ``label``
call per style and step) and are shared between tests through a module-scoped
cache, so the whole file takes well under 30 s. The behavior-cloning calibration
itself (claim C1-Highway, several training seeds) is ``course-il reproduce``'s
job; the slow test at the end trains one seed of each.
"""

from __future__ import annotations

import math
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
from course_il.envs.highway import (  # noqa: E402
    BETWEEN_LANES_OFFSET,
    BETWEEN_LANES_STEPS,
    CAR_LENGTH,
    DT,
    FAILURE_REWARD,
    HORIZON,
    LANE_CENTERS,
    LANE_WIDTH,
    LEAD_START_RANGE,
    MAX_ACCEL,
    MAX_BRAKE,
    MAX_STEER,
    MODES,
    OBS_DIM,
    OPENING_GAP_RANGE,
    ROAD_HALF_WIDTH,
    ROADWORKS_END,
    V_MAX,
    V_MIN,
    WHEELBASE,
    HighwayEnv,
)
from course_il.experts import make_expert, mixes  # noqa: E402
from course_il.experts.base import Demonstrators  # noqa: E402
from course_il.experts.highway import MIXES, STYLES, HighwayExpert, at_decision, steer_to  # noqa: E402
import env_testing  # noqa: E402  (tests/kit/env_testing.py)

ENV_ID = "course_il/Highway-v0"
N_EPISODES = 60
INFO_KEYS = {"success", "end_reason", "agent_pos", "lead_pos", "lane", "lane_offset", "ttc", "mode"}
OWN_MODE = {"patient": "patient", "overtake_left": "overtake_left", "overtake_right": "overtake_right"}


# --- many episodes in lockstep (tests/kit/env_testing.py) ------------------------------------


def run_lockstep(policies: list[Callable[[np.ndarray], np.ndarray]], seeds: list[int], **env_kwargs) -> list[dict]:
    """One episode per (policy, seed), all envs stepped together; returns each final info."""
    return env_testing.run_lockstep(lambda: HighwayEnv(**env_kwargs), policies, seeds)


@pytest.fixture(scope="module")
def experts() -> dict[str, HighwayExpert]:
    env = HighwayEnv()
    return {style: HighwayExpert(env, style) for style in STYLES}


@pytest.fixture(scope="module")
def style_results(experts) -> dict[str, list[dict]]:
    """Final info of every style on seeds 0..199 (run once, in lockstep)."""
    seeds = list(range(N_EPISODES))
    policies = [experts[s].label for s in STYLES for _ in seeds]
    infos = run_lockstep(policies, seeds * len(STYLES))
    return {s: infos[k * N_EPISODES:(k + 1) * N_EPISODES] for k, s in enumerate(STYLES)}


def drive(env: HighwayEnv, policy: Callable[[np.ndarray], np.ndarray], seed: int,
          max_steps: int | None = None) -> tuple[list[np.ndarray], list[dict]]:
    """One episode (or its first ``max_steps``): the observations before each step (and the last), the infos after."""
    obs, info = env.reset(seed=seed)
    observations, infos = [obs], []
    while max_steps is None or len(infos) < max_steps:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        observations.append(obs)
        infos.append(info)
        if terminated or truncated:
            break
    return observations, infos


# --- gymnasium API ----------------------------------------------------------------------


def test_registered_with_the_envs_own_horizon():
    env = gym.make(ENV_ID)
    assert env.spec.max_episode_steps == HORIZON == env.unwrapped.max_steps == 400
    assert isinstance(env.unwrapped, HighwayEnv) and HighwayEnv.MODES == MODES
    assert env.observation_space.shape == (OBS_DIM,) == (6,) and env.observation_space.dtype == np.float32
    assert env.action_space.shape == (2,) and env.action_space.dtype == np.float32
    assert "completed" in HighwayEnv.END_REASONS and HighwayEnv.RESET_OPTIONS == ()


@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_check_env_with_warnings_as_errors(render_mode):
    env = gym.make(ENV_ID, render_mode=render_mode)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)


def test_same_seed_same_episodes_for_200_steps():
    env_a, env_b = gym.make(ENV_ID), gym.make(ENV_ID)
    obs_a, _ = env_a.reset(seed=7)
    obs_b, _ = env_b.reset(seed=7)
    rng = np.random.default_rng(0)
    n_resets = 0
    for _ in range(200):
        np.testing.assert_array_equal(obs_a, obs_b)
        action = rng.uniform(-1, 1, 2).astype(np.float32)
        step_a, step_b = env_a.step(action), env_b.step(action)
        obs_a, obs_b = step_a[0], step_b[0]
        assert step_a[1:4] == step_b[1:4]
        np.testing.assert_array_equal(step_a[4]["agent_pos"], step_b[4]["agent_pos"])
        if step_a[2] or step_a[3]:
            n_resets += 1
            obs_a, _ = env_a.reset()
            obs_b, _ = env_b.reset()
    assert n_resets >= 1  # the unseeded resets continued the same random stream
    assert not np.array_equal(env_a.reset(seed=8)[0], gym.make(ENV_ID).reset(seed=9)[0])


@pytest.mark.parametrize(
    "action, words",
    [
        (np.array([np.nan, 0.0]), "finite"),
        (np.array([0.0, np.inf]), "finite"),
        (np.zeros(3), "shape (2,)"),
        (np.zeros((1, 2)), "shape (2,)"),
        (0.5, "shape (2,)"),
        ("left", "two numbers"),
    ],
)
def test_bad_actions_raise_value_error(action, words):
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"HighwayEnv action") as err:
        env.unwrapped.step(action)
    assert words in str(err.value)


def test_out_of_range_actions_are_clipped():
    env_a, env_b = HighwayEnv(), HighwayEnv()
    env_a.reset(seed=3)
    env_b.reset(seed=3)
    for t in range(100):  # through the roadworks and past them, until the episode ends
        step_a = env_a.step(np.array([7.0, -30.0 if t % 2 else 3.0]))
        step_b = env_b.step(np.array([1.0, -1.0 if t % 2 else 1.0]))
        np.testing.assert_array_equal(step_a[0], step_b[0])
        assert step_a[1:4] == step_b[1:4]
        if step_a[2]:
            break
    assert step_a[2] and t > 60  # it ended past the roadworks


def test_step_needs_reset_before_and_after_an_episode():
    env = HighwayEnv()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2))
    env.reset(seed=0)
    while True:
        _, _, terminated, truncated, _ = env.step(np.array([0.0, 1.0]))
        if terminated or truncated:
            break
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2))


def test_bad_constructor_and_reset_arguments():
    with pytest.raises(ValueError, match="wind_std"):
        HighwayEnv(wind_std=-1.0)
    with pytest.raises(ValueError, match="render_mode"):
        HighwayEnv(render_mode="human")
    with pytest.raises(ValueError, match="max_steps"):
        HighwayEnv(max_steps=0)
    with pytest.raises(ValueError, match="unknown option.*'lead_gap'.*accepted keys: none"):
        HighwayEnv().reset(seed=0, options={"lead_gap": 10})
    with pytest.raises(ValueError, match="dict"):
        HighwayEnv().reset(seed=0, options="lead_gap")
    np.testing.assert_array_equal(HighwayEnv().reset(seed=0, options={})[0], HighwayEnv().reset(seed=0)[0])


def test_the_horizon_is_a_constructor_argument(experts):
    env = HighwayEnv(max_steps=50)
    _, infos = drive(env, experts["patient"].label, seed=0)
    assert len(infos) == 50 and infos[-1]["end_reason"] == "completed" and infos[-1]["success"]


def test_info_on_reset_and_step():
    env = gym.make(ENV_ID)
    obs, info = env.reset(seed=0)
    assert set(info) == INFO_KEYS
    assert info["success"] is False and info["end_reason"] is None and info["mode"] == "patient"
    assert info["lane"] == 1 and info["lane_offset"] == 0.0 and obs[0] == obs[1] == 0.0
    assert info["agent_pos"].shape == (2,) and tuple(info["agent_pos"]) == (0.0, 0.0)
    assert LEAD_START_RANGE[0] <= info["lead_pos"][0] <= LEAD_START_RANGE[1] and info["lead_pos"][1] == LANE_CENTERS[1]
    assert obs[5] == 1.0  # 150 m to the end of the roadworks: clipped
    obs, reward, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert set(info) == INFO_KEYS and info["mode"] in MODES
    v = (obs[2] + 1.0) * 0.5 * V_MAX
    assert reward == pytest.approx(v / V_MAX, abs=1e-6)
    bumper_gap = info["lead_pos"][0] - info["agent_pos"][0] - CAR_LENGTH
    assert info["ttc"] == pytest.approx(bumper_gap / (-obs[4] * 20.0), rel=1e-4)  # obs[4] = dv / 20


def test_an_ego_holding_its_speed_meets_the_lead_at_the_planned_gap():
    for seed in range(20):
        env = HighwayEnv()
        obs, info = env.reset(seed=seed)
        while info["agent_pos"][0] < ROADWORKS_END:
            obs, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
        # the first step past the end of the roadworks: at most one step (<= 2.7 m) of closing past the plan
        gap = info["lead_pos"][0] - info["agent_pos"][0] - CAR_LENGTH
        assert OPENING_GAP_RANGE[0] - 1.0 < gap <= OPENING_GAP_RANGE[1] + 1e-9
        assert at_decision(obs)


@pytest.mark.slow
def test_100k_random_steps_stay_finite_and_in_the_space():
    env = HighwayEnv()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.2, 1.2, (100_000, 2))
    obs_log = np.empty((100_000, OBS_DIM), dtype=np.float32)
    rewards = np.empty(100_000)
    reasons: Counter = Counter()
    env.reset(seed=0)
    for t in range(100_000):
        obs_log[t], rewards[t], terminated, truncated, info = env.step(actions[t])
        if terminated or truncated:
            reasons[info["end_reason"]] += 1
            env.reset()
    assert obs_log.dtype == np.float32 and np.isfinite(obs_log).all() and np.isfinite(rewards).all()
    assert obs_log.min() >= -1.0 and obs_log.max() <= 1.0
    assert set(reasons) <= set(HighwayEnv.END_REASONS)
    assert sum(reasons.values()) > 1000  # random driving ends episodes quickly, exercising reset


# --- dynamics and the rules that end an episode ------------------------------------------


def test_kinematic_bicycle_and_speed_limits():
    env = HighwayEnv(wind_std=0.0)
    env.reset(seed=1)
    x0, v0 = env._x, env._v
    env.step(np.array([0.0, 1.0]))
    assert env._v == pytest.approx(v0 + MAX_ACCEL * DT) and env._x - x0 == pytest.approx(v0 * DT)
    v1 = env._v
    env.step(np.array([0.0, -0.5]))
    assert env._v == pytest.approx(v1 - 0.5 * MAX_BRAKE * DT)  # braking is stronger than throttle
    # past the roadworks, full left steering: yaw rate v sin(beta) / l_r with tan(beta) = tan(delta) / 2
    env._x, env._xl = ROADWORKS_END + 1.0, ROADWORKS_END + 500.0
    v2, psi2 = env._v, env._psi
    env.step(np.array([1.0, 0.0]))
    beta = math.atan(0.5 * math.tan(MAX_STEER))
    assert env._psi - psi2 == pytest.approx(v2 * math.sin(beta) / (0.5 * WHEELBASE) * DT)
    # braking never reverses; below V_MIN the episode ends ("stalled")
    env.reset(seed=1)
    speeds = []
    while True:
        _, reward, terminated, truncated, info = env.step(np.array([0.0, -1.0]))
        speeds.append(env._v)
        if terminated or truncated:
            break
    assert info["end_reason"] == "stalled" and reward == FAILURE_REWARD and min(speeds) >= 0.0
    assert speeds[-1] < V_MIN <= speeds[-2]


def test_the_roadworks_hold_the_car_on_the_lane_centre():
    env = HighwayEnv()
    env.reset(seed=0)
    ys = []
    while True:
        obs, _, terminated, _, info = env.step(np.array([1.0, 0.0]))  # full left, into the barrier
        assert not terminated
        if env._x >= ROADWORKS_END:
            break
        ys.append((obs[0], obs[1]))
    assert set(ys) == {(0.0, 0.0)}  # lateral position and heading held at 0
    for _ in range(5):  # past the end: the steering acts
        obs, *_ = env.step(np.array([1.0, 0.0]))
    assert obs[0] > 0.0 and obs[1] > 0.0


def test_collision_detected_by_pymunk_at_contact():
    env = HighwayEnv(wind_std=0.0)
    env.reset(seed=2)
    gaps = []
    while True:
        _, reward, terminated, truncated, info = env.step(np.array([0.0, 0.5]))
        gaps.append(info["lead_pos"][0] - info["agent_pos"][0] - CAR_LENGTH)  # bumper gap
        if terminated or truncated:
            break
    assert info["end_reason"] == "collision" and terminated and not info["success"]
    assert reward == FAILURE_REWARD
    assert gaps[-1] <= 0.0 < gaps[-2]  # the boxes touch on this step, not before


def test_steering_off_the_road():
    env = HighwayEnv(wind_std=0.0)
    env.reset(seed=0)
    while True:
        _, reward, terminated, _, info = env.step(np.array([1.0, 0.0]))
        if terminated:
            break
    assert info["end_reason"] == "off_road" and info["agent_pos"][1] > ROAD_HALF_WIDTH
    assert reward == FAILURE_REWARD


def test_between_lanes_after_15_steps_on_a_lane_line(experts):
    # a driver that holds the line between the middle and the left lane (braking as the patient driver does)
    env = HighwayEnv()
    line = LANE_CENTERS[1] + 0.5 * LANE_WIDTH

    def on_the_line(obs):
        return np.array([steer_to(obs, line), experts["patient"].label(obs)[1]], dtype=np.float32)

    _, infos = drive(env, on_the_line, seed=0)
    assert infos[-1]["end_reason"] == "between_lanes"
    off = np.array([abs(i["lane_offset"]) for i in infos]) > BETWEEN_LANES_OFFSET
    assert off[-BETWEEN_LANES_STEPS:].all()  # the last 15 steps were all off-lane ...
    runs = np.diff(np.flatnonzero(np.diff(np.r_[0, off.astype(int), 0])))[::2]
    assert runs.max() == BETWEEN_LANES_STEPS  # ... and no earlier run was that long


def test_modes_follow_the_motion(experts):
    env = HighwayEnv()
    _, infos = drive(env, experts["overtake_left"].act, seed=4)
    modes = [i["mode"] for i in infos]
    rel_x = np.array([i["agent_pos"][0] - i["lead_pos"][0] for i in infos])
    assert infos[-1]["success"] and infos[-1]["end_reason"] == "completed" and len(infos) == HORIZON
    passed_at = int(np.argmax(rel_x >= CAR_LENGTH))
    assert set(modes[:passed_at]) == {"patient", "none"}  # left the lane before passing
    assert set(modes[passed_at:]) == {"overtake_left"}  # passing decides, and the mode stays


def test_no_wind_no_drift_and_open_loop_drifts(experts):
    # calm: the patient driver stays exactly on the lane centre
    _, infos = drive(HighwayEnv(wind_std=0.0), experts["patient"].act, seed=5)
    assert max(abs(i["lane_offset"]) for i in infos) < 1e-9
    # windy: without steering feedback the car leaves its lane within the horizon
    ends = []
    for seed in range(10):
        _, infos = drive(HighwayEnv(), lambda o: experts["patient"].act(o) * np.array([0.0, 1.0], np.float32), seed)
        ends.append(infos[-1]["end_reason"])
    assert ends.count("completed") <= 1


# --- pictures ------------------------------------------------------------------------------


def test_render_is_a_uint8_frame_following_the_ego():
    env = gym.make(ENV_ID, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (128, 640, 3) and frame.dtype == np.uint8
    blue = (frame == np.array([40, 110, 220], dtype=np.uint8)).all(axis=2)
    assert 400 < blue.sum() < 600  # a 4.5 m x 2 m car at 8 px/m = 576 px
    cols = np.flatnonzero(blue.any(axis=0))
    assert abs(cols.mean() - 20 * 8) < 3  # the ego sits 20 m from the left edge
    barrier = (frame == np.array([190, 150, 60], dtype=np.uint8)).all(axis=2)
    assert barrier.sum() > 0.3 * frame.shape[0] * frame.shape[1]  # the roadworks close the side lanes
    for _ in range(20):
        env.step(np.zeros(2, dtype=np.float32))
    later = env.render()
    cols = np.flatnonzero((later == np.array([40, 110, 220], dtype=np.uint8)).all(axis=2).any(axis=0))
    assert abs(cols.mean() - 20 * 8) < 3
    red = (later == np.array([210, 50, 45], dtype=np.uint8)).all(axis=2)
    assert 400 < red.sum() < 600  # the lead car has come into view
    # without a render mode: Gymnasium's warning, once, and None; before reset: ResetNeeded
    env_testing.assert_render_conventions(HighwayEnv(), lambda: HighwayEnv(render_mode="rgb_array"))


def test_draw_uses_world_units():
    env = HighwayEnv()  # the layout needs no reset: it is the same for every episode
    fig, ax = plt.subplots()
    try:
        assert env.draw(ax, x_range=(-10.0, 400.0)) is ax
        assert ax.get_xlim() == (-10.0, 400.0)
        assert ax.get_ylim()[0] < -ROAD_HALF_WIDTH and ax.get_ylim()[1] > ROAD_HALF_WIDTH
        road = [p for p in ax.patches if p.get_height() == pytest.approx(2 * ROAD_HALF_WIDTH)]
        assert len(road) == 1 and road[0].get_width() == pytest.approx(410.0)
        works = [p for p in ax.patches if p.get_height() == pytest.approx(LANE_WIDTH)]
        assert len(works) == 2 and all(p.get_x() + p.get_width() == pytest.approx(ROADWORKS_END) for p in works)
        # the lead car's start zone covers every start of 200 episodes
        zone = [p for p in ax.patches if p.get_height() == pytest.approx(2.0)]
        assert len(zone) == 1
        lead_x = np.array([env.reset(seed=s)[1]["lead_pos"][0] for s in range(200)])
        assert zone[0].get_x() <= lead_x.min() - CAR_LENGTH / 2 + 1e-9
        assert zone[0].get_x() + zone[0].get_width() >= lead_x.max() + CAR_LENGTH / 2 - 1e-9
        with pytest.raises(ValueError, match="x_range"):
            env.draw(ax, x_range=(5.0, 5.0))
    finally:
        plt.close(fig)


# --- the scripted drivers ---------------------------------------------------------------


def test_label_batched_equals_per_row_and_act(experts):
    rng = np.random.default_rng(0)
    env = HighwayEnv()
    obs, _ = env.reset(seed=0)
    visited = [obs]
    for _ in range(150):  # states a wobbly driver reaches, next to random ones
        obs, _, terminated, truncated, _ = env.step(experts["overtake_right"].act(obs) + rng.normal(0, 0.2, 2))
        visited.append(obs)
        if terminated or truncated:
            obs, _ = env.reset()
    batch = np.concatenate([np.stack(visited), rng.uniform(-1, 1, (2000, OBS_DIM))]).astype(np.float32)
    for expert in experts.values():
        labels = expert.label(batch)
        assert labels.shape == (len(batch), 2) and labels.dtype == np.float32
        assert np.abs(labels).max() <= 1.0
        rows = np.stack([expert.label(o) for o in batch])
        np.testing.assert_allclose(labels, rows, atol=1e-6)
        np.testing.assert_array_equal(expert.act(batch[0]), expert.label(batch[0]))


def test_every_style_reaches_the_choice_in_the_same_state_and_parts_there(experts):
    """The moment of choice: identical trajectories up to the end of the roadworks, then three joint modes."""
    env = HighwayEnv()
    first_choice = []
    for seed in range(25):
        runs = {s: drive(env, experts[s].label, seed, max_steps=80)[0] for s in STYLES}
        k = int(np.argmax(at_decision(np.stack(runs["patient"]))))  # index of the first decision state
        first_choice.append(k)
        for s in STYLES:
            assert not at_decision(np.stack(runs[s][:k])).any()
            np.testing.assert_array_equal(np.stack(runs[s][:k + 1]), np.stack(runs["patient"][:k + 1]))
        # from that state on they part: (0, brake), (left, throttle), (right, throttle) for several steps
        acts = {s: experts[s].label(np.stack(runs[s][k:k + 6])) for s in STYLES}
        assert (np.abs(acts["patient"][:, 0]) < 0.1).all() and (acts["patient"][:, 1] < -0.6).all()
        for side, sign in (("overtake_left", 1.0), ("overtake_right", -1.0)):
            assert (sign * acts[side][:2, 0] > 0.3).all() and (sign * acts[side][:3, 0] > 0.1).all()
            assert (acts[side][:, 1] > 0.4).all()
    assert 50 <= min(first_choice) and max(first_choice) <= 70  # ~6 s of roadworks at 23-27 m/s


def test_hesitating_at_the_choice_fails_whichever_style_follows(experts):
    """Averaging the three styles for 0.8-1 s past the roadworks is too late for any of them (0.6 s: for most)."""
    def hesitant(style: str, steps: int):
        started: dict[int, int] = {}

        def policy(obs: np.ndarray) -> np.ndarray:
            mean = sum(experts[s].label(obs) for s in STYLES) / len(STYLES)
            own = experts[style].label(obs)
            key = id(policy)
            if at_decision(obs[None])[0]:
                started[key] = started.get(key, 0) + 1
            return mean if 0 < started.get(key, 0) <= steps else own

        return policy

    def crashed(style: str, steps: int, seed: int) -> bool:
        infos = drive(HighwayEnv(), hesitant(style, steps), seed, max_steps=110)[1]  # the choice is over by then
        return infos[-1]["end_reason"] is not None

    for style in STYLES:
        assert not any(crashed(style, 0, seed) for seed in range(2))
        assert sum(crashed(style, 6, seed) for seed in range(6)) >= 3
        assert all(crashed(style, 10, seed) for seed in range(6))


def test_expert_input_errors():
    env = HighwayEnv()
    expert = HighwayExpert(env, "patient")
    with pytest.raises(ValueError, match=r"shape \(6,\) or \(B, 6\)"):
        expert.label(np.zeros(5))
    with pytest.raises(ValueError, match=r"shape"):
        expert.label(np.zeros((2, 3, 6)))
    with pytest.raises(ValueError, match="NaN"):
        expert.label(np.full(6, np.nan))
    with pytest.raises(ValueError, match="styles: patient"):
        HighwayExpert(env, "reckless")
    with pytest.raises(TypeError, match="HighwayEnv"):
        HighwayExpert(gym.make("CartPole-v1").unwrapped, "patient")


def test_make_expert_and_mixes_are_wired():
    for env in (ENV_ID, "highway", HighwayEnv(), gym.make(ENV_ID)):
        expert = make_expert(env, "overtake_left")
        assert isinstance(expert, HighwayExpert) and expert.style == "overtake_left"
    assert set(mixes(ENV_ID)) == set(MIXES) >= {"one", "many"}
    for weights in MIXES.values():
        assert set(weights) <= set(STYLES) and sum(weights.values()) == pytest.approx(1.0)


def test_patient_driver_recovers_from_beside_the_lead_car(experts):
    # handed the wheel beside the lead car at ~12 m/s more: it holds the left lane
    # while braking, and moves back into the middle lane only once there is room
    env = HighwayEnv()
    obs, info = env.reset(seed=6)
    while abs(info["lead_pos"][0] - info["agent_pos"][0]) > 2.0:
        obs, *_, info = env.step(experts["overtake_left"].act(obs))
    assert info["lane"] == 2 and info["mode"] == "none"
    lanes = []
    while True:
        obs, _, terminated, truncated, info = env.step(experts["patient"].act(obs))
        lanes.append(info["lane"])
        if terminated or truncated:
            break
    assert info["success"] and info["lane"] == 1
    assert lanes[:10] == [2] * 10  # no swerve into the lead car
    assert info["mode"] == "overtake_left"  # it did pass the lead car, on the left


def test_every_style_takes_over_from_every_other(experts):
    # DAgger's situation: the oracle labels states another driver led to
    env = HighwayEnv()
    rng = np.random.default_rng(1)
    for first in STYLES:
        for second in STYLES:
            for seed in range(3):
                obs, _ = env.reset(seed=seed)
                switch = int(rng.integers(0, 150))
                for t in range(HORIZON):
                    obs, _, terminated, truncated, info = env.step(experts[first if t < switch else second].act(obs))
                    if terminated or truncated:
                        break
                if {first, second} == {"overtake_left", "overtake_right"} and 55 <= switch <= 75:
                    continue  # handed over in the other side's lane change, ~1 s from the lead: no way out
                assert info["success"], f"{first} -> {second} at step {switch}, seed {seed}: {info['end_reason']}"
                assert info["lane"] == 1  # everybody ends in the middle lane


@pytest.mark.parametrize("style", STYLES)
def test_each_style_succeeds_in_its_own_mode_every_time(style, style_results):
    infos = style_results[style]
    assert all(info["success"] for info in infos), Counter(info["end_reason"] for info in infos)
    assert all(info["mode"] == OWN_MODE[style] for info in infos), Counter(info["mode"] for info in infos)


def test_averaging_the_three_styles_crashes(experts):
    def averaged(obs):
        return sum(experts[s].label(obs) for s in STYLES) / len(STYLES)

    infos = run_lockstep([averaged] * N_EPISODES, list(range(N_EPISODES)))
    ends = Counter(info["end_reason"] for info in infos)
    assert ends["collision"] >= 0.95 * N_EPISODES, ends


def test_demonstrator_mixes_give_their_modes(style_results):
    # a mixture episode is (a style drawn from the mix, a seed): reuse the style rollouts
    for name, weights in MIXES.items():
        drawn = Demonstrators(weights).draw
        rng = np.random.default_rng(2024)
        modes = Counter(style_results[drawn(rng)][seed]["mode"] for seed in range(N_EPISODES))
        share = {m: modes[m] / N_EPISODES for m in MODES}
        if name == "one":
            assert share["patient"] == 1.0
        for style, w in weights.items():
            # binomial: 3.5 standard deviations of N_EPISODES draws
            tol = 3.5 * math.sqrt(w * (1 - w) / N_EPISODES) + 0.01
            assert abs(share[OWN_MODE[style]] - w) <= tol, f"mix {name}: {share} vs weights {weights}"


@pytest.mark.slow
def test_mse_behavior_cloning_succeeds_on_one_demonstrator_and_fails_on_many():
    """Claim C1-Highway on one training seed, the full recipe and the kit's loop (the env's docstring has five seeds)."""
    from course_il.recipe import FULL

    assert env_testing.mse_bc_success(ENV_ID, "one", FULL, n_episodes=50) >= 0.9
    assert env_testing.mse_bc_success(ENV_ID, "many", FULL, n_episodes=50) <= 0.3
