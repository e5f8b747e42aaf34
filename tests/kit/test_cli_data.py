"""``course-il collect`` and ``course-il show``, run in-process."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from course_il import cli
from course_il.data import Dataset


def run_cli(argv: list[str]) -> int:
    return cli.main(argv)


def test_collect_writes_a_dataset_and_prints_a_summary(tmp_path, capsys) -> None:
    out = tmp_path / "demos" / "many.npz"
    code = run_cli(["collect", "GridWorld", "--demonstrators", "many", "--episodes", "20", "--out", str(out), "--seed", "2"])
    stdout, stderr = capsys.readouterr()
    assert code == 0 and stderr == ""
    d = Dataset.load(out, env_id="course_il/GridWorld-v0")
    assert d.n_episodes == 20 and d.metadata["seed"] == 2 and d.metadata["demonstrators"] == "left:0.5,right:0.5"
    counts = d.mode_counts()
    assert sum(counts.values()) == 20 and set(counts) == {"left", "right"}
    line = stdout.strip()
    assert len(line.splitlines()) == 1
    assert f"collected 20 episodes ({len(d):,} transitions) of course_il/GridWorld-v0 from many (left:0.5,right:0.5)" in line
    assert f"success 100.0%, modes left {counts['left']}, right {counts['right']} -> {out}" in line


def test_collect_with_weighted_styles(tmp_path, capsys) -> None:
    out = tmp_path / "w.npz"
    assert run_cli(["collect", "course_il/GridWorld-v0", "-d", "left:0.7,right:0.3", "-n", "10", "-o", str(out), "-q"]) == 0
    assert "from left:0.7,right:0.3" in capsys.readouterr().out
    assert Dataset.load(out).metadata["demonstrator_weights"] == {"left": 0.7, "right": 0.3}


@pytest.mark.parametrize(
    "args, message",
    [
        (["collect", "Gridwrld", "--out", "x.npz"], "unknown environment 'Gridwrld': choose one of GridWorld, ObstacleAvoid, Highway"),
        (["collect", "GridWorld", "-d", "left,up", "--out", "x.npz"], "no demonstrator style 'up': styles are left, right"),
        (["collect", "GridWorld", "-d", "left:abc", "--out", "x.npz"], "cannot read the weight"),
        (["collect", "GridWorld", "--episodes", "0", "--out", "x.npz"], "--episodes must be at least 1, got 0"),
        (["collect", "GridWorld", "--out", "x.csv"], "--out must be a .npz file"),
        (["collect", "GridWorld", "--seed", "-3", "--out", "x.npz"], "--seed must be >= 0"),
        (["show", "Nowhere", "--out", "x.gif"], "unknown environment 'Nowhere'"),
        (["show", "ObstacleAvoid", "-d", "up", "--out", "x.gif"], "has no demonstrator style 'up': styles are left, right"),
        (["show", "ObstacleAvoid", "--out", "x.mp4"], "--out must end in .gif or .png"),
        (["show", "ObstacleAvoid", "--fps", "100", "--out", "x.gif"], "--fps must be in (0, 50]"),
    ],
)
def test_bad_input_exits_2_with_a_message(tmp_path, monkeypatch, capsys, args, message) -> None:
    monkeypatch.chdir(tmp_path)
    assert run_cli(args) == 2
    stdout, stderr = capsys.readouterr()
    assert stderr.startswith(f"course-il {args[0]}: error: ") and message in stderr
    assert "Traceback" not in stderr and stdout == ""
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_unwritable_output_exits_2(tmp_path, capsys) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    assert run_cli(["collect", "GridWorld", "-n", "2", "--out", str(blocker / "d.npz")]) == 2
    assert run_cli(["show", "GridWorld", "--out", str(blocker / "g.png")]) == 2
    stderr = capsys.readouterr().err
    assert stderr.count("error: cannot write") == 2 and "Traceback" not in stderr


def test_show_gif_has_the_episode_frames(tmp_path, capsys) -> None:
    out = tmp_path / "oa.gif"
    code = run_cli(["show", "ObstacleAvoid", "--demonstrator", "right", "--seed", "1", "--max-steps", "30", "--out", str(out)])
    stdout = capsys.readouterr().out
    assert code == 0
    assert f"wrote {out}: course_il/ObstacleAvoid-v0, demonstrator 'right', seed 1: 30 steps, max_steps (failure)" in stdout
    with Image.open(out) as gif:
        assert gif.n_frames == 31  # after the reset and after each of the 30 steps
        assert gif.info["duration"] >= 20
        first = np.asarray(gif.convert("RGB"))
        gif.seek(30)
        last = np.asarray(gif.convert("RGB"))
    assert first.ndim == 3 and not np.array_equal(first, last)  # the agent moved


def test_show_png_is_a_figure_of_a_full_episode(tmp_path, capsys) -> None:
    out = tmp_path / "grid.png"
    assert run_cli(["show", "GridWorld", "--out", str(out)]) == 0
    assert "demonstrator 'left', seed 0: 12 steps, goal (success), mode left" in capsys.readouterr().out
    with Image.open(out) as png:
        assert png.format == "PNG" and png.width > 800 and png.height > 300


@pytest.mark.parametrize("command", ["collect", "show"])
def test_help_reads_well(command, capsys) -> None:
    with pytest.raises(SystemExit) as exit_info:
        run_cli([command, "--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    assert "examples:" in text and f"course-il {command} " in text and "GridWorld, ObstacleAvoid, Highway" in text
