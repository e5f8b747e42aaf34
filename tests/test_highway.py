"""Highway: the environment's API and rules, and its scripted drivers.

The 200-episode statistics run every style in lockstep (one batched ``label``
call per style and step) and are shared between tests through a module-scoped
cache, so the whole file takes a few seconds.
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
    MAX_ACCEL,
    MAX_STEER,
    MODES,
    ROAD_HALF_WIDTH,
    V_MAX,
    WHEELBASE,
    HighwayEnv,
)
from course_il.experts import make_expert, mixes  # noqa: E402
from course_il.experts.base import Demonstrators  # noqa: E402
from course_il.experts.highway import MIXES, STYLES, HighwayExpert  # noqa: E402
import lockstep  # noqa: E402  (tests/lockstep.py)

ENV_ID = "course_il/Highway-v0"
N_EPISODES = 200
OWN_MODE = {"patient": "stay", "overtake_left": "overtake_left", "overtake_right": "overtake_right"}
INFO_KEYS = {"success", "end_reason", "agent_pos", "lead_pos", "lane", "lane_offset", "ttc", "mode"}


# --- many episodes in lockstep (tests/lockstep.py) ------------------------------------


def run_lockstep(policies: list[Callable[[np.ndarray], np.ndarray]], seeds: list[int], **env_kwargs) -> list[dict]:
    """One episode per (policy, seed), all envs stepped together; returns each final info.

    A policy maps obs (B, 5) -> actions (B, 2); episodes that share a policy
    (equal callables, e.g. the same expert's ``label``) are labelled in one call per step.
    """
    return lockstep.run_lockstep(lambda: HighwayEnv(**env_kwargs), policies, seeds)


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


# --- gymnasium API ----------------------------------------------------------------------


def test_registered_with_the_envs_own_horizon():
    env = gym.make(ENV_ID)
    assert env.spec.max_episode_steps == HORIZON == 400
    assert isinstance(env.unwrapped, HighwayEnv) and HighwayEnv.MODES == MODES
    assert env.observation_space.shape == (5,) and env.observation_space.dtype == np.float32
    assert env.action_space.shape == (2,) and env.action_space.dtype == np.float32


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
        # mostly sensible driving so that episodes are long, with random jolts
        action = (0.3 * rng.uniform(-1, 1, 2)).astype(np.float32)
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
    for _ in range(5):
        obs_a = env_a.step(np.array([7.0, -30.0]))[0]
        obs_b = env_b.step(np.array([1.0, -1.0], dtype=np.float32))[0]
        np.testing.assert_array_equal(obs_a, obs_b)


def test_step_needs_reset_before_and_after_an_episode():
    env = HighwayEnv()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2))
    env.reset(seed=0)
    while True:
        _, _, terminated, truncated, _ = env.step(np.array([1.0, 1.0]))
        if terminated or truncated:
            break
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2))


def test_bad_constructor_and_reset_arguments():
    with pytest.raises(ValueError, match="wind_std"):
        HighwayEnv(wind_std=-1.0)
    with pytest.raises(ValueError, match="render_mode"):
        HighwayEnv(render_mode="human")
    with pytest.raises(ValueError, match="unknown option.*'lead_gap'.*accepted keys: none"):
        HighwayEnv().reset(seed=0, options={"lead_gap": 10})
    with pytest.raises(ValueError, match="max_steps"):
        HighwayEnv(max_steps=0)
    HighwayEnv().reset(seed=0, options={})


def test_info_on_reset_and_step():
    env = gym.make(ENV_ID)
    _, info = env.reset(seed=0)
    assert set(info) == INFO_KEYS
    assert info["success"] is False and info["end_reason"] is None and info["mode"] == "stay"
    assert info["lane"] == 1 and abs(info["lane_offset"]) <= 0.3
    assert info["agent_pos"].shape == (2,) and info["agent_pos"][0] == 0.0
    assert 40.0 <= info["lead_pos"][0] <= 60.0 and info["lead_pos"][1] == LANE_CENTERS[1]
    obs, reward, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert set(info) == INFO_KEYS and info["mode"] in MODES
    v = (obs[2] + 1.0) * 0.5 * V_MAX
    assert reward == pytest.approx(v / V_MAX, abs=1e-6)
    bumper_gap = info["lead_pos"][0] - info["agent_pos"][0] - CAR_LENGTH
    assert info["ttc"] == pytest.approx(bumper_gap / (-obs[4] * 20.0), rel=1e-4)  # obs[4] = dv / 20


@pytest.mark.slow
def test_100k_random_steps_stay_finite_and_in_the_space():
    env = HighwayEnv()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.2, 1.2, (100_000, 2))
    obs_log = np.empty((100_000, 5), dtype=np.float32)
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
    x0, v0, psi0 = env._x, env._v, env._psi
    obs, *_ = env.step(np.array([0.0, 1.0]))
    assert env._v == pytest.approx(v0 + MAX_ACCEL * DT)
    assert env._x - x0 == pytest.approx(v0 * math.cos(psi0) * DT)
    assert env._psi == pytest.approx(psi0)  # no steering, no turning
    # full left steering: yaw rate v sin(beta) / l_r with tan(beta) = tan(delta) / 2
    v1, psi1 = env._v, env._psi
    env.step(np.array([1.0, 0.0]))
    beta = math.atan(0.5 * math.tan(MAX_STEER))
    assert env._psi - psi1 == pytest.approx(v1 * math.sin(beta) / (0.5 * WHEELBASE) * DT)
    # braking never reverses
    env.reset(seed=1)
    for _ in range(60):
        env.step(np.array([0.0, -1.0]))
    assert env._v == 0.0


def test_collision_detected_by_pymunk_at_contact():
    env = HighwayEnv(wind_std=0.0)
    env.reset(seed=2)
    gaps = []
    while True:
        _, reward, terminated, truncated, info = env.step(np.array([0.0, 1.0]))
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
    # the average of two drivers holds the line between the middle and the left lane
    env = HighwayEnv()
    obs, _ = env.reset(seed=0)
    offsets = []
    while True:
        action = 0.5 * (experts["patient"].label(obs) + experts["overtake_left"].label(obs))
        obs, _, terminated, truncated, info = env.step(action)
        offsets.append(abs(info["lane_offset"]))
        if terminated or truncated:
            break
    assert info["end_reason"] == "between_lanes"
    off = np.array(offsets) > BETWEEN_LANES_OFFSET
    assert off[-BETWEEN_LANES_STEPS:].all()  # the last 15 steps were all off-lane ...
    runs = np.diff(np.flatnonzero(np.diff(np.r_[0, off.astype(int), 0])))[::2]
    assert runs.max() == BETWEEN_LANES_STEPS  # ... and no earlier run was that long


def test_modes_follow_the_motion(experts):
    env = HighwayEnv()
    obs, info = env.reset(seed=4)
    modes, rel_x = [info["mode"]], []
    while True:
        obs, _, terminated, truncated, info = env.step(experts["overtake_left"].act(obs))
        modes.append(info["mode"])
        rel_x.append(info["agent_pos"][0] - info["lead_pos"][0])
        if terminated or truncated:
            break
    assert info["success"] and info["end_reason"] == "completed" and len(rel_x) == HORIZON
    passed_at = int(np.argmax(np.array(rel_x) >= CAR_LENGTH)) + 1  # index into modes
    assert set(modes[:passed_at]) == {"stay", "none"}  # left the lane before passing
    assert set(modes[passed_at:]) == {"overtake_left"}  # passing decides, and the mode stays


def test_no_wind_no_drift_and_open_loop_drifts(experts):
    # calm: the patient driver settles exactly on the lane centre
    env = HighwayEnv(wind_std=0.0)
    obs, _ = env.reset(seed=5)
    for t in range(150):
        obs, _, _, _, info = env.step(experts["patient"].act(obs))
    assert abs(info["lane_offset"]) < 1e-3
    # windy: without steering feedback the car leaves its lane within the horizon
    ends = []
    for seed in range(10):
        env = HighwayEnv()
        obs, _ = env.reset(seed=seed)
        while True:
            action = experts["patient"].act(obs) * np.array([0.0, 1.0], dtype=np.float32)
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        ends.append(info["end_reason"])
    assert ends.count("completed") <= 1


# --- pictures ------------------------------------------------------------------------------


def test_render_is_a_uint8_frame_following_the_ego():
    env = gym.make(ENV_ID, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (128, 640, 3) and frame.dtype == np.uint8
    blue = (frame == np.array([40, 110, 220], dtype=np.uint8)).all(axis=2)
    red = (frame == np.array([210, 50, 45], dtype=np.uint8)).all(axis=2)
    assert 400 < blue.sum() < 600 and 400 < red.sum() < 600  # 4.5 m x 2 m cars at 8 px/m = 576 px
    cols = np.flatnonzero(blue.any(axis=0))
    assert abs(cols.mean() - 20 * 8) < 3  # the ego sits 20 m from the left edge
    for _ in range(20):
        env.step(np.zeros(2, dtype=np.float32))
    cols = np.flatnonzero((env.render() == np.array([40, 110, 220], dtype=np.uint8)).all(axis=2).any(axis=0))
    assert abs(cols.mean() - 20 * 8) < 3
    bare = HighwayEnv()
    with pytest.warns(UserWarning, match="render_mode"):
        assert bare.render() is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert bare.render() is None  # warned once only
    with pytest.raises(gym.error.ResetNeeded, match="reset"):
        HighwayEnv(render_mode="rgb_array").render()


def test_draw_uses_world_units():
    env = HighwayEnv()  # the layout needs no reset: it is the same for every episode
    fig, ax = plt.subplots()
    try:
        assert env.draw(ax, x_range=(-10.0, 200.0)) is ax
        assert ax.get_xlim() == (-10.0, 200.0)
        assert ax.get_ylim()[0] < -ROAD_HALF_WIDTH and ax.get_ylim()[1] > ROAD_HALF_WIDTH
        road = [p for p in ax.patches if p.get_height() == pytest.approx(2 * ROAD_HALF_WIDTH)]
        assert len(road) == 1 and road[0].get_width() == pytest.approx(210.0)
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
    for _ in range(100):  # states a wobbly driver reaches, next to random ones
        obs, _, terminated, truncated, _ = env.step(experts["overtake_right"].act(obs) + rng.normal(0, 0.2, 2))
        visited.append(obs)
        if terminated or truncated:
            obs, _ = env.reset()
    batch = np.concatenate([np.stack(visited), rng.uniform(-1, 1, (2000, 5))]).astype(np.float32)
    for expert in experts.values():
        labels = expert.label(batch)
        assert labels.shape == (len(batch), 2) and labels.dtype == np.float32
        assert np.abs(labels).max() <= 1.0
        rows = np.stack([expert.label(o) for o in batch])
        np.testing.assert_allclose(labels, rows, atol=1e-6)
        np.testing.assert_array_equal(expert.act(batch[0]), expert.label(batch[0]))


def test_styles_disagree_at_the_start(experts):
    # the lecture's multimodal, correlated joint action: (0, brake), (left, gas), (right, gas)
    env = HighwayEnv()
    starts = np.stack([env.reset(seed=s)[0] for s in range(50)])
    act = {s: experts[s].label(starts) for s in STYLES}
    # the patient driver only corrects its start offset, and brakes unless the gap is large
    assert np.abs(act["patient"][:, 0]).max() < 0.2 and act["patient"][:, 1].mean() < -0.5
    assert (act["patient"][:, 1] < 0.1).all()
    assert (act["overtake_left"][:, 0] > 0.4).all() and (act["overtake_left"][:, 1] > 0.5).all()
    assert (act["overtake_right"][:, 0] < -0.4).all() and (act["overtake_right"][:, 1] > 0.5).all()


def test_expert_input_errors():
    env = HighwayEnv()
    expert = HighwayExpert(env, "patient")
    with pytest.raises(ValueError, match=r"shape \(5,\) or \(B, 5\)"):
        expert.label(np.zeros(4))
    with pytest.raises(ValueError, match=r"shape"):
        expert.label(np.zeros((2, 3, 5)))
    with pytest.raises(ValueError, match="NaN"):
        expert.label(np.full(5, np.nan))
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
            for seed in range(8):
                obs, _ = env.reset(seed=seed)
                switch = int(rng.integers(0, 120))
                for t in range(HORIZON):
                    obs, _, terminated, truncated, info = env.step(experts[first if t < switch else second].act(obs))
                    if terminated or truncated:
                        break
                assert info["success"], f"{first} -> {second} at step {switch}, seed {seed}: {info['end_reason']}"
                assert info["lane"] == 1  # everybody ends in the middle lane


@pytest.mark.slow
@pytest.mark.parametrize("style", STYLES)
def test_each_style_succeeds_in_its_own_mode(style, style_results):
    infos = style_results[style]
    success = np.mean([info["success"] for info in infos])
    own = np.mean([info["mode"] == OWN_MODE[style] for info in infos])
    assert success >= 0.99, f"{style}: success {success:.3f} < 0.99 over {N_EPISODES} episodes"
    assert own >= 0.99, f"{style}: own mode {OWN_MODE[style]} in {own:.3f} of episodes"


@pytest.mark.slow
@pytest.mark.parametrize("other", ["overtake_left", "overtake_right"])
def test_averaging_patient_and_overtaking_crashes(other, experts):
    patient, overtaker = experts["patient"], experts[other]

    def averaged(obs):
        return 0.5 * (patient.label(obs) + overtaker.label(obs))

    infos = run_lockstep([averaged] * N_EPISODES, list(range(N_EPISODES)))
    crashed = np.mean([info["end_reason"] in ("collision", "between_lanes") for info in infos])
    assert crashed >= 0.90, f"patient + {other} averaged: crashed in {crashed:.3f} < 0.90 of episodes"


@pytest.mark.slow
def test_demonstrator_mixes_give_their_modes(style_results):
    # a mixture episode is (a style drawn from the mix, a seed): reuse the style rollouts
    for name, weights in MIXES.items():
        drawn = Demonstrators(weights).draw
        rng = np.random.default_rng(2024)
        modes = Counter(style_results[drawn(rng)][seed]["mode"] for seed in range(N_EPISODES))
        share = {m: modes[m] / N_EPISODES for m in MODES}
        if name == "one":
            assert share["stay"] >= 0.99 and share["overtake_left"] == share["overtake_right"] == 0.0
        for style, w in weights.items():
            # binomial: 3.5 standard deviations of N_EPISODES draws (1/3 -> +-0.117, 1/2 -> +-0.124)
            tol = 3.5 * math.sqrt(w * (1 - w) / N_EPISODES) + 0.01
            assert abs(share[OWN_MODE[style]] - w) <= tol, f"mix {name}: {share} vs weights {weights}"
        if name == "two":
            assert 0.40 <= share["stay"] <= 0.60 and 0.40 <= share["overtake_left"] <= 0.60
