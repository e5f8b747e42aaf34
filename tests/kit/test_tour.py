"""Figures: trajectory plots, colours, GIF/PNG writing, and the expert tour."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image

import course_il
from course_il.data import collect_trajectories
from course_il.tour import expert_tour
from course_il.viz import color_map, frames_of, plot_trajectories, rollout_gif, save_gif, save_png
from course_il.viz.plots import PALETTE

GRID = "course_il/GridWorld-v0"


def test_color_map_is_stable_and_semantic() -> None:
    a = color_map(["right", "left"], order=("none", "left", "right"))
    b = color_map(["left", "right", "none", "mixed"], order=("left", "right", "mixed", "none"))
    assert a["left"] == b["left"] == PALETTE[0] and a["right"] == b["right"] == PALETTE[1]
    assert len(set(b.values())) == 4
    hw = color_map(["patient", "overtake_left", "overtake_right"],
                   order=("patient", "overtake_left", "overtake_right", "none"))
    assert hw["overtake_left"] == PALETTE[0] and hw["overtake_right"] == PALETTE[1]
    assert hw["patient"] not in (PALETTE[0], PALETTE[1])
    # two keys never share a colour, even if both mean "left"
    both = color_map(["left", "overtake_left"])
    assert both["left"] == PALETTE[0] and both["overtake_left"] != PALETTE[0]


def test_plot_trajectories_draws_each_path_coloured_by_mode() -> None:
    trajs = collect_trajectories(GRID, "many", 8, seed=0, progress=False)
    ax = Figure().subplots()
    env = gym.make(GRID)
    n_lines_map = len(env.unwrapped.draw(Figure().subplots()).lines)
    plot_trajectories(env, trajs, ax=ax, jitter=0.1)
    paths = ax.lines[n_lines_map:]
    assert len(paths) == 8  # one line per episode (no failure markers: all succeeded)
    modes = [t.mode for t in trajs]
    colors = color_map(modes, ("none", "left", "right"))
    assert [p.get_color() for p in paths] == [colors[m] for m in modes]
    # the path is the trajectory (up to the constant jitter shift)
    xy = np.column_stack(paths[0].get_data())
    shift = xy - trajs[0].agent_pos
    assert np.allclose(shift, shift[0]) and np.all(np.abs(shift[0]) <= 0.1)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == [f"left ({modes.count('left')})", f"right ({modes.count('right')})"]
    with pytest.raises(ValueError, match="color_by"):
        plot_trajectories(env, trajs, ax=Figure().subplots(), color_by="speed")


def test_failed_episodes_are_marked() -> None:
    trajs = collect_trajectories(GRID, "one", 3, seed=0, progress=False)
    trajs[1].success = False
    ax = plot_trajectories(GRID, trajs, ax=Figure().subplots(), color_by="success")
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["success (2)", "failure (1)"]  # the colour says it: no second "failed (1)" entry
    assert sum(line.get_marker() == "x" for line in ax.lines) == 1
    ax = plot_trajectories(GRID, trajs, ax=Figure().subplots(), color_by="mode")
    assert [t.get_text() for t in ax.get_legend().get_texts()][-1] == "failed (1)"


def test_one_colour_one_meaning() -> None:
    from course_il.viz.plots import END_COLORS, END_PALETTE, MODE_COLORS

    # a mode is never also an end reason: the two palettes share no colour
    assert not set(MODE_COLORS.values()) & (set(END_COLORS.values()) | set(END_PALETTE))
    for env_id in ("course_il/ObstacleAvoid-v0", "course_il/Highway-v0", GRID):
        env = gym.make(env_id).unwrapped
        modes = color_map(list(env.MODES), env.MODES)
        ends = color_map(list(env.END_REASONS), env.END_REASONS, END_PALETTE)
        assert len(set(modes.values())) == len(modes) and len(set(ends.values())) == len(ends), env_id
        assert not set(modes.values()) & set(ends.values()), (env_id, modes, ends)
        if "goal" in ends or "completed" in ends:  # success is green everywhere
            assert END_COLORS["success"] in ends.values()


def test_map_labels_stay_above_the_paths() -> None:
    ax = plot_trajectories(GRID, collect_trajectories(GRID, "many", 4, seed=0, progress=False), ax=Figure().subplots())
    texts = {t.get_text(): t.get_zorder() for t in ax.texts}
    assert {"S", "G"} <= set(texts) and min(texts.values()) > max(line.get_zorder() for line in ax.lines)


def test_action_field_draws_no_arrow_inside_an_obstacle_or_past_the_goal() -> None:
    import torch

    from course_il.viz.action_field import _free_positions, plot_action_field

    env = gym.make("course_il/ObstacleAvoid-v0").unwrapped
    c = env.course
    grid = np.stack(np.meshgrid(np.linspace(0, c.length, 200), np.linspace(-3, 3, 60)), -1).reshape(-1, 2)
    free = _free_positions(env, grid)
    assert len(free) > 100
    assert np.all(np.abs(free[:, 1]) < c.half_width_at(free[:, 0]))  # not in a wall
    for xk in c.fork_x:
        assert np.all(np.hypot(free[:, 0] - xk, free[:, 1]) > c.obstacle_radius)
    assert np.all(free[:, 0] < c.goal_x)
    demos = __import__("course_il.data", fromlist=["collect_demos"]).collect_demos(
        "course_il/ObstacleAvoid-v0", "many", 2, seed=0, progress=False)
    ax = plot_action_field(env, lambda obs: torch.zeros(len(obs), 2), demos, ax=Figure().subplots())
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[-1] == "policy's action" and all(l.startswith("demos: ") for l in labels[:-1])
    assert all(h.get_linestyle() == "-" for h in ax.get_legend().legend_handles[:-1])  # demos are lines, shown as lines


def test_frames_gif_and_png_round_trip(tmp_path) -> None:
    from course_il.experts import make_expert

    env = gym.make(GRID, render_mode="rgb_array")
    frames = frames_of(env, make_expert(env, "left"), seed=0)
    assert len(frames) == 13 and frames[0].dtype == np.uint8 and frames[0].ndim == 3  # 12 steps + the start
    gif = save_gif(frames, tmp_path / "a.gif", fps=10, every=5)
    with Image.open(gif) as im:
        assert im.n_frames == 4  # frames 0, 5, 10 and the last (12)
        assert im.info["duration"] == 100
        im.seek(3)
        np.testing.assert_allclose(np.asarray(im.convert("RGB"), dtype=float).mean(), frames[-1].mean(), atol=3)
    png = save_png(frames[-1], tmp_path / "last.png")
    np.testing.assert_array_equal(np.asarray(Image.open(png).convert("RGB")), frames[-1])
    assert len(frames_of(GRID, make_expert(env, "right"), seed=0, max_steps=3)) == 4
    with pytest.raises(ValueError, match="uint8"):
        save_png(frames[0].astype(np.float32), tmp_path / "x.png")
    with pytest.raises(ValueError, match="fps"):
        save_gif(frames, tmp_path / "x.gif", fps=100)
    with pytest.raises(ValueError, match=".gif"):
        save_gif(frames, tmp_path / "x.png")
    with pytest.raises(ValueError, match="at least one frame"):
        save_gif([], tmp_path / "x.gif")


def test_rollout_gif_writes_one_seeded_episode(tmp_path, monkeypatch) -> None:
    from course_il.experts import make_expert
    from course_il.viz import media

    made, make = [], gym.make

    def recording_make(*args, **kwargs):
        env = make(*args, **kwargs)
        closed, close = [], env.close
        env.close = lambda: (closed.append(True), close())[1]
        made.append((kwargs, closed))
        return env

    monkeypatch.setattr(media.gym, "make", recording_make)
    expert = make_expert(GRID, "left")
    gif, traj = rollout_gif("GridWorld", expert, 0, tmp_path / "a.gif", every=5, max_episode_steps=3)
    monkeypatch.undo()
    assert len(traj) == 3 and len(traj.frames) == 4 and traj.seed == 0
    rendering = [(kw["max_episode_steps"], closed) for kw, closed in made if kw.get("render_mode") == "rgb_array"]
    assert rendering == [(3, [True])]  # the env it made: with the keyword, and closed
    with Image.open(gif) as im:
        assert im.n_frames == 2 and im.info["duration"] == 50  # frames 0 and the last; 20 fps
    env = gym.make(GRID, render_mode="rgb_array")
    _, again = rollout_gif(env, expert, 0, tmp_path / "b.gif")
    np.testing.assert_array_equal(again.frames[3], traj.frames[3])  # an env handed in is used, and left open
    assert env.unwrapped.render().shape == traj.frames[0].shape


def test_tour_on_gridworld(tmp_path, capsys) -> None:
    rows = expert_tour(tmp_path, n_episodes=6, env_ids=["GridWorld"])
    assert [r["mix"] for r in rows] == list(course_il.experts.mixes(GRID))
    for row in rows:
        assert row["episodes"] == 6 and row["success_rate"] == 1.0 and row["mean_length"] == pytest.approx(12.0)
        assert sum(row["mode_counts"].values()) == 6
        assert row["ci95"][1] == 1.0 and row["ci95"][0] == pytest.approx(0.6097, abs=1e-3)
    assert rows[0]["mode_counts"] == {"left": 6}
    out = capsys.readouterr().out
    assert "mean length" in out and "one: left" in out and "100.0% [61.0, 100.0]" in out
    with Image.open(tmp_path / "tour_GridWorld.png") as im:
        assert im.width > 600 and im.height > 300


@pytest.mark.slow
def test_tour_on_every_env_writes_its_figures(tmp_path) -> None:
    rows = expert_tour(tmp_path, fast=True, verbose=False)
    envs = {r["env_id"] for r in rows}
    assert envs == set(course_il.ENV_IDS)
    assert len(rows) == sum(len(course_il.experts.mixes(e)) for e in envs)
    assert all(r["success_rate"] >= 0.95 for r in rows)
    for env_id in envs:
        assert (tmp_path / f"tour_{env_id.split('/')[1][:-3]}.png").stat().st_size > 10_000


def test_tour_module_entry_point_checks_its_arguments(capsys) -> None:
    from course_il.tour import main

    assert main(["--episodes", "0"]) == 2
    assert "--episodes must be at least 1" in capsys.readouterr().err


def test_map_figures_have_no_empty_band() -> None:
    from course_il.viz import figure_for, map_aspect

    env = gym.make("course_il/ObstacleAvoid-v0")
    aspect, fixed = map_aspect(env)
    fig, axes = figure_for(env, rows=2, width=10.0, extra=0.9)
    assert fixed and len(axes) == 2
    assert fig.get_size_inches()[1] == pytest.approx(2 * (10.0 / aspect + 0.9))  # the map's own height, per panel
