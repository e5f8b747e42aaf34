"""GridWorld environment and its exact shortest-path expert."""

from __future__ import annotations

import warnings

import gymnasium as gym
import matplotlib
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import course_il  # noqa: F401  (registers the environments)
import env_testing  # tests/kit/env_testing.py
from course_il.envs.gridworld import DOWN, GOAL_REWARD, LAVA_REWARD, LEFT, MAPS, RIGHT, STEP_REWARD, UP, GridWorldEnv
from course_il.experts import Demonstrators, make_expert
from course_il.experts.gridworld import GridWorldExpert

matplotlib.use("Agg")

ENV_ID = "course_il/GridWorld-v0"
MAP_NAMES = tuple(MAPS)
INFO_KEYS = {"success", "end_reason", "mode", "agent_pos", "cell", "slipped"}


def run_episode(env: gym.Env, agent, seed: int) -> tuple[list[np.ndarray], list[int], dict]:
    """A local rollout loop: (observations, actions, final info)."""
    if hasattr(agent, "reset"):
        agent.reset(seed)
    obs, info = env.reset(seed=seed)
    all_obs, acts = [obs], []
    while True:
        a = agent.act(obs)
        obs, _, terminated, truncated, info = env.step(a)
        all_obs.append(obs)
        acts.append(a)
        if terminated or truncated:
            return all_obs, acts, info


# ------------------------------------------------------------------ the env API
@pytest.mark.parametrize("map_name", MAP_NAMES)
def test_check_env_passes_with_warnings_as_errors(map_name: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(ENV_ID, map_name=map_name, render_mode="rgb_array").unwrapped)
        check_env(gym.make(ENV_ID, map_name=map_name, slip=0.2).unwrapped)


def test_same_seed_gives_identical_episodes() -> None:
    # slip makes the dynamics use the env's generator
    envs = [gym.make(ENV_ID, map_name="pillar", slip=0.3) for _ in range(2)]
    actions = np.random.default_rng(0).integers(0, 4, size=200)
    resets = 0
    (o1, i1), (o2, i2) = envs[0].reset(seed=7), envs[1].reset(seed=7)
    for a in actions:
        np.testing.assert_array_equal(o1, o2)
        assert i1.keys() == i2.keys() == INFO_KEYS
        for k in i1:
            np.testing.assert_array_equal(i1[k], i2[k])
        s1, s2 = envs[0].step(a), envs[1].step(a)
        o1, r1, te1, tr1, i1 = s1
        o2, r2, te2, tr2, i2 = s2
        assert (r1, te1, tr1) == (r2, te2, tr2)
        if te1 or tr1:
            (o1, i1), (o2, i2) = envs[0].reset(), envs[1].reset()
            resets += 1
    # and the slips did happen (a different seed gives a different walk)
    e3 = gym.make(ENV_ID, map_name="pillar", slip=0.3)
    e3.reset(seed=8)
    envs[0].reset(seed=7)
    cells = [(envs[0].step(a)[4]["cell"], e3.step(a)[4]["cell"]) for a in actions[:10]]
    assert any(c1 != c2 for c1, c2 in cells)


@pytest.mark.parametrize(
    "action",
    [4, -1, 1.0, float("nan"), np.float32(1.0), True, np.bool_(True), "up", None, np.array([1]), np.array([[2]]),
     np.array(1.0), np.int64(7), [1]],
)
def test_invalid_actions_raise_value_error(action) -> None:
    env = GridWorldEnv("pillar")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="GridWorld action must be an integer in 0..3"):
        env.step(action)


@pytest.mark.parametrize("action", [1, np.int64(1), np.int32(1), np.uint8(1), np.array(1), np.array(1, dtype=np.int8)])
def test_integer_like_actions_are_accepted(action) -> None:
    env = GridWorldEnv("pillar")
    env.reset(seed=0)
    _, _, _, _, info = env.step(action)
    assert info["cell"] == (9, 6)  # one step right of S = (9, 5)


def test_bad_constructor_arguments_name_the_choices() -> None:
    with pytest.raises(ValueError, match="pillar, cliff, lava_corridor, four_rooms"):
        GridWorldEnv("maze_that_does_not_exist")
    for slip in (1.0, -0.1, float("nan"), "0.1"):
        with pytest.raises(ValueError, match=r"slip must be a probability in \[0, 1\)"):
            GridWorldEnv("pillar", slip=slip)
    with pytest.raises(ValueError, match="max_steps"):
        GridWorldEnv("pillar", max_steps=0)
    with pytest.raises(ValueError, match="render_mode"):
        GridWorldEnv("pillar", render_mode="human")


def test_step_before_reset_and_after_the_end_raise() -> None:
    env = GridWorldEnv("cliff")
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(UP)
    env.reset(seed=0)
    env.step(RIGHT)  # into the lava
    with pytest.raises(RuntimeError, match="after the episode ended"):
        env.step(UP)


def test_random_steps_stay_finite_and_inside_the_space() -> None:
    """100,000 random steps with resets, all maps, with slip."""
    rng = np.random.default_rng(1)
    n_per_map = 100_000 // len(MAP_NAMES) + 1
    for map_name in MAP_NAMES:
        env = GridWorldEnv(map_name, slip=0.1, max_steps=200)
        space = env.observation_space
        obs_buf = np.empty((n_per_map, env.obs_dim), dtype=np.float32)
        rewards = np.empty(n_per_map)
        env.reset(seed=0)
        for t, a in enumerate(rng.integers(0, 4, size=n_per_map).tolist()):
            obs, reward, terminated, truncated, info = env.step(a)
            obs_buf[t], rewards[t] = obs, reward
            if t % 997 == 0:
                assert space.contains(obs)
                assert info.keys() == INFO_KEYS and info["mode"] in env.MODES
            if terminated or truncated:
                env.reset()
        assert obs_buf.dtype == np.float32 and np.isfinite(obs_buf).all()
        assert obs_buf.min() >= -1.0 and obs_buf.max() <= 1.0
        assert np.isin(rewards, [STEP_REWARD, GOAL_REWARD, LAVA_REWARD]).all()
        # each observation is two coordinates plus a one-hot
        np.testing.assert_array_equal(obs_buf[:, 2:].sum(axis=1), 1.0)


def test_rewards_and_episode_ends() -> None:
    env = GridWorldEnv("cliff", max_steps=5)
    obs, info = env.reset(seed=0)
    assert info == {**info, "success": False, "end_reason": None, "mode": "none", "cell": (4, 1)}
    np.testing.assert_allclose(info["agent_pos"], [1.5, 4.5])
    _, r, te, tr, info = env.step(RIGHT)
    assert (r, te, tr, info["success"], info["end_reason"]) == (LAVA_REWARD, True, False, False, "lava")

    env.reset(seed=0)
    for t in range(5):
        _, r, te, tr, info = env.step(LEFT)  # into the wall: stays at S
        assert r == pytest.approx(STEP_REWARD) and info["cell"] == (4, 1)
    assert (te, tr, info["end_reason"], info["success"]) == (False, True, "time_limit", False)

    env = GridWorldEnv("cliff")
    env.reset(seed=0, options={"start_cell": (3, 10)})
    _, r, te, tr, info = env.step(DOWN)
    assert (r, te, tr, info["success"], info["end_reason"]) == (GOAL_REWARD, True, False, True, "goal")
    with pytest.raises(ValueError, match="not a floor cell"):
        env.reset(options={"start_cell": (4, 3)})  # lava


def test_registered_horizon_matches_the_env_horizon() -> None:
    env = gym.make(ENV_ID)
    assert env.spec.max_episode_steps == env.unwrapped.max_steps == 200


def test_obs_and_cells_convert_both_ways() -> None:
    for map_name in MAP_NAMES:
        env = GridWorldEnv(map_name)
        H, W = env.shape
        assert env.n_cells == H * W and env.observation_space.shape == (2 + H * W,)
        cells = np.argwhere(np.ones(env.shape, dtype=bool))  # (H*W, 2)
        obs = env.cell_to_obs(cells)
        assert obs.shape == (H * W, env.obs_dim) and obs.dtype == np.float32
        rows, cols = env.obs_to_cell(obs)
        np.testing.assert_array_equal(np.stack([rows, cols], axis=1), cells)
        assert env.obs_to_cell(env.cell_to_obs((2, 3))) == (2, 3)
    env = GridWorldEnv("pillar")
    with pytest.raises(ValueError, match="shape"):
        env.obs_to_cell(np.zeros(5, dtype=np.float32))
    with pytest.raises(ValueError, match="does not encode a cell"):
        env.obs_to_cell(np.full(env.obs_dim, 0.123, dtype=np.float32))
    with pytest.raises(ValueError, match="outside map"):
        env.cell_to_obs((11, 0))


def test_pillar_modes_follow_the_side_passed_for_any_policy() -> None:
    env = GridWorldEnv("pillar")
    _, info = env.reset(seed=0)
    assert info["mode"] == "none"
    # go round the left by hand: S = (9, 5); pillar in rows 4..6, cols 4..6
    for a in (LEFT, LEFT, UP, UP, UP):
        _, _, _, _, info = env.step(a)
    assert info["cell"] == (6, 3) and info["mode"] == "left"
    # come back and go round the right: the last side passed counts
    for a in (DOWN, DOWN, DOWN, RIGHT, RIGHT, RIGHT, RIGHT, UP, UP, UP, UP, UP):
        _, _, _, _, info = env.step(a)
    assert info["cell"] == (4, 7) and info["mode"] == "right"
    env = GridWorldEnv("cliff")
    assert not env.pillar_side.any()


def test_slip_moves_perpendicular_at_the_given_rate() -> None:
    slip = 0.3
    env = GridWorldEnv("pillar", slip=slip, max_steps=10_000)
    n, n_slipped, n_perpendicular = 0, 0, 0
    env.reset(seed=3)
    rng = np.random.default_rng(4)
    for _ in range(4000):
        # back and forth along the open row 8, away from walls, so every move is visible
        env.reset(options={"start_cell": (8, 5)})
        a = int(rng.choice([LEFT, RIGHT, UP, DOWN]))
        _, _, _, _, info = env.step(a)
        dr, dc = info["cell"][0] - 8, info["cell"][1] - 5
        intended = {UP: (-1, 0), RIGHT: (0, 1), DOWN: (1, 0), LEFT: (0, -1)}[a]
        n += 1
        n_slipped += info["slipped"]
        perpendicular = (dr, dc) != intended and abs(dr) + abs(dc) == 1 and (dr * intended[0] + dc * intended[1]) == 0
        n_perpendicular += perpendicular
        assert perpendicular == info["slipped"]
    # binomial(4000, 0.3): std 0.0072, so +-0.03 is four standard deviations
    assert abs(n_slipped / n - slip) < 0.03
    assert n_perpendicular == n_slipped


def test_render_and_draw() -> None:
    env = GridWorldEnv("pillar", render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    px = env.CELL_PX
    assert img.dtype == np.uint8 and img.shape == (11 * px, 11 * px, 3)
    # the agent disk is drawn in the start cell (9, 5) and nowhere else
    agent = np.all(img == env._AGENT_COLOUR, axis=-1)
    rows, cols = np.nonzero(agent)
    assert agent.sum() > 0.25 * px * px
    assert rows.min() >= 9 * px and rows.max() < 10 * px and cols.min() >= 5 * px and cols.max() < 6 * px
    bare = GridWorldEnv("pillar")
    bare.reset(seed=0)
    env_testing.assert_render_conventions(bare, lambda: GridWorldEnv("pillar", render_mode="rgb_array"))

    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    assert env.draw(ax) is ax
    assert ax.get_xlim() == (0.0, 11.0) and ax.get_ylim() == (11.0, 0.0)  # y down, like the map
    assert len(ax.images) == 1 and ax.images[0].get_extent() == [0, 11, 11, 0]
    plt.close(fig)


# ------------------------------------------------------------------ the expert
@pytest.mark.parametrize("map_name", MAP_NAMES)
@pytest.mark.parametrize("style", GridWorldExpert.STYLES)
def test_each_style_succeeds_on_each_map(map_name: str, style: str) -> None:
    env = gym.make(ENV_ID, map_name=map_name)
    expert = make_expert(env, style)
    shortest = expert.distance(env.unwrapped.cell_to_obs(env.unwrapped.start_cell))
    infos = [run_episode(env, expert, seed)[2] for seed in range(200)]
    lengths = [len(run_episode(env, expert, seed)[1]) for seed in range(3)]
    assert np.mean([i["success"] for i in infos]) >= 0.99
    assert lengths == [shortest] * 3  # a shortest path, every time
    assert {"pillar": 12, "cliff": 11, "lava_corridor": 69, "four_rooms": 16}[map_name] == shortest


@pytest.mark.parametrize("map_name", ["pillar", "four_rooms"])
def test_left_and_right_styles_give_the_two_modes(map_name: str) -> None:
    env = gym.make(ENV_ID, map_name=map_name)
    for style in ("left", "right"):
        expert = make_expert(env, style)
        modes = {run_episode(env, expert, seed)[2]["mode"] for seed in range(20)}
        assert modes == {style}
    # a coin at every step passes on both sides, about equally often
    expert = make_expert(env, "random")
    modes = [run_episode(env, expert, seed)[2]["mode"] for seed in range(200)]
    assert 0.35 <= modes.count("left") / 200 <= 0.65 and modes.count("left") + modes.count("right") == 200


def test_many_demonstrators_give_each_mode_about_half_the_time() -> None:
    env = gym.make(ENV_ID, map_name="pillar")
    experts = {s: make_expert(env, s) for s in GridWorldExpert.STYLES}
    rng = np.random.default_rng(0)
    for mix, expected in (("many", (0.4, 0.6)), ("one", (1.0, 1.0))):
        demonstrators = Demonstrators(GridWorldExpert.MIXES[mix])
        modes = [run_episode(env, experts[demonstrators.draw(rng)], seed)[2]["mode"] for seed in range(200)]
        share_left = modes.count("left") / 200
        assert expected[0] <= share_left <= expected[1]
        assert modes.count("left") + modes.count("right") == 200


def test_label_agrees_with_act_and_works_batched() -> None:
    for map_name in MAP_NAMES:
        env = gym.make(ENV_ID, map_name=map_name, slip=0.2)
        for style in GridWorldExpert.STYLES:
            expert = make_expert(env, style)
            obs_list, acts, _ = run_episode(env, expert, seed=5)
            obs = np.stack(obs_list[:-1])
            labels = expert.label(obs)
            assert labels.dtype == np.int64 and labels.shape == (len(acts),)
            optimal = expert.optimal_actions(obs)
            assert optimal.shape == (len(acts), 4) and optimal[np.arange(len(acts)), labels].all()
            assert optimal[np.arange(len(acts)), acts].all()
            if style != "random":
                np.testing.assert_array_equal(labels, acts)
                assert [expert.label(o) for o in obs] == acts
                assert all(type(expert.label(o)) is int for o in obs[:3])


def test_label_of_every_cell_walks_a_shortest_path() -> None:
    """Oracle labels from any reachable cell, not only visited ones, lower the distance by one."""
    env = GridWorldEnv("four_rooms")
    expert = GridWorldExpert(env, "right")
    free = np.argwhere(np.isfinite(expert.distance_map))
    obs = env.cell_to_obs(free)
    labels = expert.label(obs)
    nxt = env.transitions[free[:, 0] * env.shape[1] + free[:, 1], labels]
    dist = expert.dist
    at_goal = dist[free[:, 0] * env.shape[1] + free[:, 1]] == 0
    np.testing.assert_array_equal(dist[nxt][~at_goal], expert.distance(obs)[~at_goal] - 1)


def test_label_of_lava_goal_and_wall_cells() -> None:
    env = GridWorldEnv("cliff")
    expert = GridWorldExpert(env, "left")
    assert expert.label(env.cell_to_obs((4, 5))) == UP  # out of the lava, the shortest way on
    assert expert.label(env.cell_to_obs((4, 10))) in range(4)  # the goal: any action is fine
    assert expert.distance(env.cell_to_obs((4, 10))) == 0
    with pytest.raises(ValueError, match="no shortest path"):
        expert.label(env.cell_to_obs((0, 0)))  # a wall


def test_random_style_is_seeded_and_label_does_not_disturb_act() -> None:
    env = gym.make(ENV_ID, map_name="pillar")
    e1, e2 = make_expert(env, "random"), make_expert(env, "random")
    obs_a, acts_a, _ = run_episode(env, e1, seed=11)
    e2.reset(11)
    obs, _ = env.reset(seed=11)
    acts_b = []
    for _ in acts_a:
        e2.label(np.stack([obs] * 4))  # labelling in between must not change the rollout
        acts_b.append(e2.act(obs))
        obs, *_ = env.step(acts_b[-1])
    assert acts_a == acts_b
    assert len({tuple(run_episode(env, e1, seed)[1]) for seed in range(10)}) > 1


def test_expert_with_slip_still_reaches_the_goal() -> None:
    env = gym.make(ENV_ID, map_name="pillar", slip=0.2)
    expert = make_expert(env, "left")
    infos = [run_episode(env, expert, seed)[2] for seed in range(50)]
    assert np.mean([i["success"] for i in infos]) >= 0.98  # walls everywhere else: only the clock can stop it


def test_expert_rejects_bad_arguments() -> None:
    env = GridWorldEnv("pillar")
    with pytest.raises(ValueError, match="left, right, random"):
        GridWorldExpert(env, "up")
    with pytest.raises(TypeError, match="GridWorldEnv"):
        GridWorldExpert(gym.make("CartPole-v1"), "left")
    expert = GridWorldExpert(env, "left")
    with pytest.raises(ValueError, match="use label"):
        expert.act(np.stack([env.cell_to_obs((8, 5))] * 2))


# ------------------------------------------------------------------ conventions and the corridor
def test_conventions_reset_options_end_reasons_and_horizon() -> None:
    env = GridWorldEnv("pillar")
    assert GridWorldEnv.RESET_OPTIONS == ("start_cell",) and GridWorldEnv.MODES == ("none", "left", "right")
    assert set(GridWorldEnv.END_REASONS) == {"goal", "lava", "time_limit"}
    _, info = env.reset(seed=0, options={"start_cell": None})
    assert info["cell"] == env.start_cell
    _, info = env.reset(seed=0, options={"start_cell": (8, 5)})
    assert info["cell"] == (8, 5)
    with pytest.raises(ValueError, match="accepted keys: 'start_cell'"):
        env.reset(seed=0, options={"start": (8, 5)})
    with pytest.raises(ValueError, match="options must be a dict"):
        env.reset(seed=0, options=[(8, 5)])
    with pytest.raises(ValueError, match="max_steps"):
        GridWorldEnv("pillar", max_steps=2.5)
    env = GridWorldEnv("pillar", max_steps=3)
    env.reset(seed=0)
    out = [env.step(UP) for _ in range(3)]
    assert [o[3] for o in out] == [False, False, True] and out[-1][4]["end_reason"] == "time_limit"
    made = gym.make(ENV_ID, map_name="pillar", max_steps=300, max_episode_steps=300)
    assert made.unwrapped.max_steps == 300
    assert "Returns" in GridWorldEnv.step.__doc__ or "returns" in GridWorldEnv.step.__doc__
    assert "start_cell" in GridWorldEnv.reset.__doc__


def test_lava_corridor_expert_walks_the_corridor_and_labels_up_on_the_shoulder() -> None:
    env = GridWorldEnv("lava_corridor")
    assert env.shape == (5, 72)
    expert = GridWorldExpert(env, "left")
    obs_list, acts, info = run_episode(env, expert, seed=0)
    assert info["success"] and len(acts) == 69 and set(acts) == {RIGHT}
    assert all(env.obs_to_cell(o)[0] == 1 for o in obs_list)  # never leaves the corridor row
    shoulder = np.array([(2, c) for c in range(1, 71)])
    assert (expert.label(env.cell_to_obs(shoulder)) == UP).all()  # back to the corridor, everywhere
    # a step down from the shoulder is lava
    env.reset(seed=0, options={"start_cell": (2, 10)})
    _, reward, terminated, _, info = env.step(DOWN)
    assert terminated and info["end_reason"] == "lava" and reward == LAVA_REWARD and not info["success"]
    # the shoulder ends against the wall under the goal: "right" there stays put
    env.reset(seed=0, options={"start_cell": (2, 70)})
    _, _, terminated, _, info = env.step(RIGHT)
    assert not terminated and info["cell"] == (2, 70)
