"""PushT: the environment's API and rules, exact coverage, and its scripted expert.

The 200-episode expert statistics step many envs in lockstep (one batched ``label``
call per style and step) and are cached per module, so the slow tests share them.
"""

from __future__ import annotations

import math
import warnings
from collections import Counter

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import course_il  # noqa: F401  (registers the environments)
import env_testing  # tests/kit/env_testing.py
from course_il.envs.pusht import (
    GOAL_POSE,
    MAX_STEPS,
    MODES,
    T_AREA,
    PushTEnv,
    clip_convex,
    coverage,
    keypoints,
    polygon_area,
    t_boxes,
)
from course_il.experts import make_expert, mixes, styles
from course_il.experts.pusht import PushTExpert

ENV_ID = "course_il/PushT-v0"
INFO_KEYS = {"success", "end_reason", "coverage", "max_coverage", "agent_pos", "block_pose", "turn", "mode"}


def goal_shifted(along: float = 0.0, across: float = 0.0, turn: float = 0.0) -> tuple[float, float, float]:
    """The goal pose moved ``along`` the bar (body x), ``across`` it (body y) and turned by ``turn``."""
    x, y, a = GOAL_POSE
    c, s = math.cos(a), math.sin(a)
    return (x + c * along - s * across, y + s * along + c * across, a + turn)


# --- coverage --------------------------------------------------------------------------------


def test_coverage_is_exactly_one_at_the_goal_and_zero_far_away() -> None:
    assert coverage(GOAL_POSE) == pytest.approx(1.0, abs=1e-12)
    assert coverage(np.array(GOAL_POSE)) == pytest.approx(1.0, abs=1e-12)
    assert coverage((100.0, 100.0, 0.0)) == 0.0
    assert coverage(goal_shifted(turn=2 * math.pi)) == pytest.approx(1.0, abs=1e-12)
    assert sum(polygon_area(b) for b in t_boxes(GOAL_POSE)) == pytest.approx(T_AREA) == 6300.0


@pytest.mark.parametrize("d", [0.5, 3.0, 10.0, 25.0])
def test_coverage_of_shifts_has_the_closed_form(d: float) -> None:
    # along the bar both boxes lose a strip d wide: d * (30 + 90); across it (towards the stem) the bar
    # loses a strip d * 120 and the stem d * 30, but the shifted bar covers d * 30 of the goal's stem
    assert coverage(goal_shifted(along=d)) == pytest.approx(1 - d * 120 / T_AREA, abs=1e-12)
    assert coverage(goal_shifted(along=-d)) == pytest.approx(1 - d * 120 / T_AREA, abs=1e-12)
    assert coverage(goal_shifted(across=d)) == pytest.approx(1 - d * 120 / T_AREA, abs=1e-12)


def test_coverage_of_the_t_turned_upside_down_about_the_bar_centre() -> None:
    # turned by pi about the body origin (the middle of the bar's outer edge), the turned bar spans body
    # y in [-30, 0] and its stem [-120, -30]: they touch the goal T only along a line
    assert coverage(goal_shifted(turn=math.pi)) == pytest.approx(0.0, abs=1e-12)
    # shifted back by 30 across, the bars coincide (3600 of 6300) and the stems point away from each other
    assert coverage(goal_shifted(across=30.0, turn=math.pi)) == pytest.approx(3600 / 6300, abs=1e-12)


def test_coverage_of_a_small_turn_about_the_bar_centre() -> None:
    # turned about the body origin (the middle of the bar's outer edge): the T is mirror-symmetric about
    # its stem's axis, so turns of +a and -a lose the same area, and the loss grows with the angle
    small, large = coverage(goal_shifted(turn=0.02)), coverage(goal_shifted(turn=0.05))
    assert small == pytest.approx(coverage(goal_shifted(turn=-0.02)), abs=1e-12)
    assert 1.0 > small > large > 0.8


def test_clip_convex_of_squares() -> None:
    square = [(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0)]
    shifted = [(1.0, 1.0), (3.0, 1.0), (3.0, 3.0), (1.0, 3.0)]
    assert polygon_area(clip_convex(square, shifted)) == pytest.approx(1.0)
    assert polygon_area(clip_convex(square, list(reversed(shifted)))) == pytest.approx(1.0)  # orientation-free
    diamond = [(1.0, -0.5), (2.5, 1.0), (1.0, 2.5), (-0.5, 1.0)]  # |x-1| + |y-1| <= 1.5 cuts four corners
    assert polygon_area(clip_convex(square, diamond)) == pytest.approx(4.0 - 4 * 0.5 * 0.5**2)
    assert clip_convex(square, [(5.0, 5.0), (6.0, 5.0), (6.0, 6.0)]) == []


def test_coverage_matches_a_pixel_count() -> None:
    rng = np.random.default_rng(0)
    ys, xs = np.mgrid[0:512, 0:512] + 0.5

    def mask(pose):
        m = np.zeros(xs.shape, dtype=bool)
        for box in t_boxes(pose):
            inside = np.ones(xs.shape, dtype=bool)
            n = len(box)
            area = sum(box[i][0] * box[(i + 1) % n][1] - box[(i + 1) % n][0] * box[i][1] for i in range(n))
            for i in range(n):
                (x0, y0), (x1, y1) = box[i], box[(i + 1) % n]
                inside &= np.sign(area) * ((x1 - x0) * (ys - y0) - (y1 - y0) * (xs - x0)) >= 0
            m |= inside
        return m

    goal = mask(GOAL_POSE)
    for _ in range(5):
        pose = np.array(GOAL_POSE) + rng.normal(0, [20, 20, 0.4])
        counted = (mask(pose) & goal).sum() / goal.sum()
        assert coverage(pose) == pytest.approx(counted, abs=0.01)


# --- the environment -------------------------------------------------------------------------


@pytest.mark.parametrize("obs_type", ["state", "keypoints"])
@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_check_env_passes_with_warnings_as_errors(render_mode: str | None, obs_type: str) -> None:
    env = gym.make(ENV_ID, render_mode=render_mode, obs_type=obs_type)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    assert env.spec.max_episode_steps == MAX_STEPS == env.unwrapped.max_steps == 300


def test_spaces_reset_info_and_the_start_distribution() -> None:
    env = PushTEnv()
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    assert env.observation_space == gym.spaces.Box(-1.0, 1.0, (5,), np.float32)
    assert PushTEnv(obs_type="keypoints").observation_space.shape == (18,)
    obs, info = env.reset(seed=3)
    assert set(info) == INFO_KEYS and info["mode"] == "none" and info["end_reason"] is None
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    starts = np.array([env.reset(seed=s)[1]["agent_pos"] for s in range(300)])
    assert starts.min() >= 50 and starts.max() < 450
    assert np.all(starts == np.round(starts))  # integers, as the benchmark draws them
    np.testing.assert_array_equal(env.reset(seed=7)[0], env.reset(seed=7)[0])


def test_reset_reproduces_gym_pushts_start_states() -> None:
    # gym-pusht 0.1.8 (pymunk 6), seed 0: its reset observation, recorded once (benchmarks/pusht_parity.py)
    env = PushTEnv()
    env.reset(seed=0)
    np.testing.assert_allclose(env.state[:4], [390.0, 304.0, 241.54255640895335, 268.5169735431818], atol=1e-9)
    assert env.state[4] % (2 * np.pi) == pytest.approx(3.3990368971690628, abs=1e-12)


def test_reset_to_a_state_and_bad_options() -> None:
    env = PushTEnv()
    obs, info = env.reset(options={"state": [100.0, 100.0, *GOAL_POSE]})
    np.testing.assert_allclose(info["agent_pos"], [100.0, 100.0])
    # the angle turns the T about its centre of gravity (0, 45): the body origin moves (as in the benchmark)
    assert info["coverage"] < 1.0
    for bad in ({"state": [1, 2, 3]}, {"state": [0.0, 0.0, 256, 256, 0.0]}, {"state": [256, 256, 256, 256, np.nan]}):
        with pytest.raises(ValueError, match="options\\['state'\\]"):
            env.reset(options=bad)
    with pytest.raises(ValueError, match="unknown option"):
        env.reset(options={"reset_to_state": [256, 400, 256, 300, 0.0]})


def test_reset_on_the_goal_after_undoing_the_cog_turn_covers_fully() -> None:
    env = PushTEnv()
    # state whose origin ends on the goal: origin_before = goal_origin + (R(a) - I) cog
    x, y, a = GOAL_POSE
    cog = np.array([0.0, 45.0])
    R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    before = np.array([x, y]) + R @ cog - cog
    _, info = env.reset(options={"state": [60.0, 60.0, *before, a]})
    assert info["coverage"] == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(info["block_pose"], GOAL_POSE, atol=1e-9)
    _, reward, terminated, truncated, info = env.step(np.array([-0.75, -0.75]))  # stay away
    assert terminated and not truncated and info["success"] and info["end_reason"] == "goal" and reward == 1.0


def test_two_envs_with_the_same_seed_stay_identical() -> None:
    a, b = PushTEnv(), PushTEnv()
    b.reset(seed=5)
    for _ in range(20):  # leave contact state behind in b
        b.step(np.array([0.0, 0.0]))
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (200, 2)).astype(np.float32)
    oa, _ = a.reset(seed=11)
    ob, _ = b.reset(seed=11)
    np.testing.assert_array_equal(oa, ob)
    for act in actions:
        ra, rb = a.step(act), b.step(act)
        np.testing.assert_array_equal(ra[0], rb[0])
        assert ra[1:4] == rb[1:4] and ra[4]["coverage"] == rb[4]["coverage"]
        if ra[2] or ra[3]:
            break


def test_bad_actions_raise_and_out_of_range_actions_are_clipped() -> None:
    env = PushTEnv()
    env.reset(seed=0)
    for bad, msg in [(np.zeros(3), r"shape \(2,\)"), (np.zeros((1, 2)), r"shape \(2,\)"),
                     (np.array([np.nan, 0.0]), "finite"), (np.array([0.0, np.inf]), "finite")]:
        with pytest.raises(ValueError, match=msg):
            env.step(bad)
    env_testing.assert_clipped(PushTEnv, np.array([5.0, -3.0]), np.array([1.0, -1.0]))
    with pytest.raises(RuntimeError, match="before reset"):
        PushTEnv().step(np.zeros(2))


def test_the_agent_follows_its_target_under_pd_control() -> None:
    env = PushTEnv()
    env.reset(options={"state": [100.0, 100.0, 400.0, 400.0, 0.0]})
    target = np.array([150.0, 120.0])
    for _ in range(15):
        _, _, _, _, info = env.step(env.target_to_action(target))
    np.testing.assert_allclose(info["agent_pos"], target, atol=0.5)
    np.testing.assert_allclose(info["block_pose"][:2], env.state[2:4])  # untouched


def test_pushing_moves_the_block_which_stops_when_released() -> None:
    env = PushTEnv()
    # the bar lies flat (angle 0), its outer edge at y = 300; push it down (+y) from above at its middle
    env.reset(options={"state": [256.0, 250.0, 256.0, 300.0, 0.0]})
    start = env.state[2:4].copy()
    for _ in range(10):
        env.step(env.target_to_action([256.0, 330.0]))
    moved = env.state[2:4] - start
    assert moved[1] > 20 and abs(moved[0]) < 1.0 and abs(env.state[4]) < 1e-3  # a straight push through the cog
    env.step(env.target_to_action([256.0, 200.0]))  # back off
    held = env.state[2:5].copy()
    for _ in range(5):
        env.step(env.target_to_action([256.0, 200.0]))
    np.testing.assert_allclose(env.state[2:5], held)  # no pushing, no motion


def test_observations_stay_in_the_box_when_the_block_is_squeezed_into_a_wall() -> None:
    # the kinematic agent has infinite mass: it can squeeze the block a little into a wall, as in the
    # benchmark (same physics; a corner-seeking agent even squeezes it partly through); the observation is
    # clipped to [-1, 1] and stays finite
    env = PushTEnv(obs_type="keypoints")
    rng = np.random.default_rng(3)
    env.reset(seed=0)
    lowest, highest = 512.0, 0.0
    for t in range(3000):
        # corner-seeking random actions push the block into the walls
        obs, reward, terminated, truncated, info = env.step(np.sign(rng.uniform(-1, 1, 2)).astype(np.float32))
        assert env.observation_space.contains(obs) and 0.0 <= reward <= 1.0
        pts = keypoints(info["block_pose"])
        lowest, highest = min(lowest, pts.min()), max(highest, pts.max())
        if terminated or truncated:
            env.reset(seed=t)
    assert lowest < 20.0 and highest > 492.0 and np.isfinite([lowest, highest]).all()  # the walls were reached


def test_truncates_at_the_horizon() -> None:
    env = PushTEnv(max_steps=7)
    env.reset(seed=0)
    for t in range(7):
        _, _, terminated, truncated, info = env.step(np.array([-0.9, -0.9]))
    assert truncated and not terminated and info["end_reason"] == "time_limit" and not info["success"]
    with pytest.raises(RuntimeError, match="episode ended"):
        env.step(np.zeros(2))
    with pytest.raises(ValueError, match="max_steps"):
        PushTEnv(max_steps=0)


def test_obs_state_round_trip_for_both_obs_types() -> None:
    rng = np.random.default_rng(4)
    states = np.column_stack([rng.uniform(150, 350, (100, 4)), rng.uniform(0, 2 * np.pi, 100)])
    for obs_type in ("state", "keypoints"):
        obs = PushTEnv.state_to_obs(states, obs_type)
        back = PushTEnv.obs_to_state(obs)
        np.testing.assert_allclose(back[:, :4], states[:, :4], atol=0.05)
        np.testing.assert_allclose(np.angle(np.exp(1j * (back[:, 4] - states[:, 4]))), 0.0, atol=1e-3)
    env = PushTEnv(obs_type="keypoints")
    obs, _ = env.reset(seed=2)
    np.testing.assert_allclose(PushTEnv.state_to_obs(env.state, "keypoints"), obs, atol=1e-6)


def test_mode_follows_the_blocks_net_rotation() -> None:
    env = PushTEnv()
    # push the end of the bar (body x = +50) down: the T turns clockwise on screen (angle grows)
    env.reset(options={"state": [306.0, 250.0, 256.0, 300.0, 0.0]})
    modes = []
    for _ in range(20):
        _, _, _, _, info = env.step(env.target_to_action([306.0, 360.0]))
        modes.append(info["mode"])
    assert info["turn"] > math.pi / 6 and modes[0] == "none" and modes[-1] == "cw" and set(modes) <= set(MODES)
    env.reset(options={"state": [206.0, 250.0, 256.0, 300.0, 0.0]})
    for _ in range(20):
        _, _, _, _, info = env.step(env.target_to_action([206.0, 360.0]))
    assert info["mode"] == "ccw"


def test_render_shows_goal_block_and_agent() -> None:
    env = PushTEnv(render_mode="rgb_array")
    with pytest.raises(RuntimeError, match="before reset"):
        env.render()
    env.reset(options={"state": [60.0, 60.0, 400.0, 60.0, 0.0]})
    frame = env.render()
    assert frame.shape == (512, 512, 3) and frame.dtype == np.uint8
    count = lambda rgb: int(np.all(frame == rgb, axis=-1).sum())  # noqa: E731
    assert count((65, 105, 225)) == pytest.approx(math.pi * 15**2, rel=0.05)
    assert count((119, 136, 153)) == pytest.approx(T_AREA, rel=0.03)
    assert count((144, 238, 144)) == pytest.approx(T_AREA, rel=0.03)  # goal and block do not overlap here
    with pytest.warns(UserWarning, match="without a render mode"):
        assert PushTEnv().render() is None  # no render mode: a warning and None


# --- the expert ------------------------------------------------------------------------------

N_EPISODES = 200
_FINALS: dict[str, list[dict]] = {}


def style_finals(style: str) -> list[dict]:
    """Final infos of 200 seeded episodes of one style, stepped in lockstep (cached for the module)."""
    if style not in _FINALS:
        expert = PushTExpert(PushTEnv(), style)
        _FINALS[style] = env_testing.run_lockstep(PushTEnv, [expert.label] * N_EPISODES, list(range(N_EPISODES)))
    return _FINALS[style]


def wilson_low(k: int, n: int, z: float = 1.96) -> float:
    p = k / n
    return (p + z * z / (2 * n) - z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))) / (1 + z * z / n)


def test_expert_interface_styles_and_mixes() -> None:
    assert styles(ENV_ID) == PushTExpert.STYLES == ("short", "cw", "ccw")
    assert set(mixes(ENV_ID)) == {"one", "many"} and mixes(ENV_ID)["many"].styles == ("cw", "ccw")
    expert = make_expert(ENV_ID, "cw")
    assert isinstance(expert, PushTExpert) and expert.style == "cw"
    assert isinstance(make_expert(gym.make(ENV_ID), "ccw"), PushTExpert)
    with pytest.raises(ValueError, match="style"):
        PushTExpert(PushTEnv(), "left")
    with pytest.raises(TypeError, match="PushTEnv"):
        PushTExpert(gym.make("course_il/GridWorld-v0"), "cw")


def test_label_is_batched_and_reads_both_obs_types() -> None:
    rng = np.random.default_rng(5)
    states = np.column_stack([rng.uniform(60, 450, (64, 2)), rng.uniform(120, 390, (64, 2)), rng.uniform(-np.pi, np.pi, 64)])
    for style in PushTExpert.STYLES:
        expert = PushTExpert(PushTEnv(), style)
        obs = PushTEnv.state_to_obs(states, "state")
        batch = expert.label(obs)
        assert batch.shape == (64, 2) and batch.dtype == np.float32 and np.all(np.abs(batch) <= 1.0)
        rows = np.stack([expert.label(o) for o in obs])
        np.testing.assert_allclose(batch, rows, atol=1e-6)
        np.testing.assert_array_equal(expert.act(obs[0]), rows[0])
        # the keypoint observation describes the same states: the same actions (up to float32 rounding)
        kp = expert.label(PushTEnv.state_to_obs(states, "keypoints"))
        assert np.mean(np.abs(kp - batch) < 0.01) > 0.9


def test_label_rejects_bad_observations() -> None:
    expert = PushTExpert(PushTEnv(), "short")
    for bad, msg in [(np.zeros(4), r"\(5,\)"), (np.zeros((2, 2, 5)), r"\(5,\)"), (np.array([0.0, np.nan, 0, 0, 0]), "finite")]:
        with pytest.raises(ValueError, match=msg):
            expert.label(bad)


def test_the_styles_turn_the_t_their_own_way() -> None:
    goal = GOAL_POSE[2]
    angles = goal - np.radians(np.arange(-179.0, 180.0, 1.0))  # errors from -179 to +179 degrees
    short, cw, ccw = (PushTExpert(PushTEnv(), s).angle_error(angles) for s in ("short", "cw", "ccw"))
    np.testing.assert_allclose(short, np.radians(np.arange(-179.0, 180.0, 1.0)), atol=1e-9)
    assert cw.min() >= -math.pi / 3 - 1e-9 and cw.max() <= 2 * math.pi
    assert ccw.max() <= math.pi / 3 + 1e-9 and ccw.min() >= -2 * math.pi
    small = np.abs(short) < math.pi / 3
    np.testing.assert_allclose(cw[small], short[small])  # near the goal angle all styles agree
    np.testing.assert_allclose(ccw[small], short[small])
    assert np.all(np.sign(cw[~small]) == 1) and np.all(np.sign(ccw[~small]) == -1)


def test_the_walk_round_the_t_is_continuous_but_opposite_the_contact() -> None:
    # the disk carried round a still T at 130 px from its centre of gravity (0.5 degree steps): the
    # chosen contact does not depend on where the disk walks, so the commanded target moves by about
    # 1 px per step and jumps once, where the short way round flips (opposite the contact's entry)
    expert = PushTExpert(PushTEnv(), "short")
    rng = np.random.default_rng(0)
    phi = np.radians(np.arange(0.0, 360.0, 0.5))
    for _ in range(4):
        x, y, a = rng.uniform(180, 330), rng.uniform(180, 330), rng.uniform(0, 2 * np.pi)
        cog = np.array([x - math.sin(a) * 45.0, y + math.cos(a) * 45.0])
        agent = cog + 130.0 * np.stack([np.cos(phi), np.sin(phi)], axis=-1)
        states = np.column_stack([agent, np.tile([x, y, a], (len(phi), 1))])
        target = (expert.label(PushTEnv.state_to_obs(states)) + 1.0) * 256.0
        step = np.linalg.norm(np.diff(np.vstack([target, target[:1]]), axis=0), axis=-1)
        assert np.sum(step > 10.0) == 1 and np.median(step) < 2.0, np.sort(step)[-3:]  # the previous expert: 3-11 jumps


def test_each_style_succeeds_on_a_few_seeds() -> None:
    policies, seeds = [], []
    for style in PushTExpert.STYLES:
        expert = PushTExpert(PushTEnv(), style)
        policies += [expert.label] * 4
        seeds += [1, 2, 3, 4]
    finals = env_testing.run_lockstep(PushTEnv, policies, seeds)
    assert sum(f["success"] for f in finals) >= 11, [f["max_coverage"] for f in finals]
    # seeds 1-4 start 170-300 degrees clockwise of the goal angle: cw turns clockwise, ccw the other way
    assert [f["mode"] for f in finals[4:8]].count("cw") >= 3
    assert [f["mode"] for f in finals[8:]].count("ccw") >= 3


@pytest.mark.slow
@pytest.mark.parametrize("style", PushTExpert.STYLES)
def test_each_style_succeeds_in_at_least_90_percent_of_200_episodes(style: str) -> None:
    finals = style_finals(style)
    k = sum(f["success"] for f in finals)
    assert k / N_EPISODES >= 0.9 and wilson_low(k, N_EPISODES) >= 0.8, k  # measured: 97.6-99.8 % (500 episodes)
    assert np.mean([f["max_coverage"] for f in finals]) >= 0.93


@pytest.mark.slow
def test_cw_and_ccw_demonstrators_split_the_modes_and_their_average_fails() -> None:
    cw, ccw = style_finals("cw"), style_finals("ccw")
    assert Counter(f["mode"] for f in cw)["cw"] >= 0.6 * N_EPISODES
    assert Counter(f["mode"] for f in ccw)["ccw"] >= 0.6 * N_EPISODES
    a, b = PushTExpert(PushTEnv(), "cw"), PushTExpert(PushTEnv(), "ccw")

    def averaged(obs: np.ndarray) -> np.ndarray:
        return 0.5 * (a.label(obs) + b.label(obs))

    finals = env_testing.run_lockstep(PushTEnv, [averaged] * 60, list(range(60)))
    assert np.mean([f["success"] for f in finals]) <= 0.5  # measured 0.28: only starts near the goal angle


def test_draw_lays_out_the_workspace_in_pixels_with_y_down() -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    env = PushTEnv()
    env.reset(seed=0)
    ax = Figure().subplots()
    env.draw(ax, agent=True)
    assert ax.get_xlim() == (0.0, 512.0) and ax.get_ylim() == (512.0, 0.0)
    polygons = [p for p in ax.patches if type(p).__name__ == "Polygon"]
    assert len(polygons) == 4  # the goal's two boxes and the block's
    circles = [p for p in ax.patches if type(p).__name__ == "Circle"]
    assert len(circles) == 1 and circles[0].center == pytest.approx(tuple(env.state[:2]))
