"""``course-il show``: one expert rollout, rendered to a GIF or a PNG figure."""

from __future__ import annotations

import argparse
import sys

HELP = "render one expert rollout as an animated GIF or a PNG figure"
DESCRIPTION = """\
Play one seeded episode of an environment's scripted expert and render it.

  FILE.gif  the rendered frames of the episode (env.render()), looping
  FILE.png  a figure: the map with the episode's path (coloured by its mode,
            a dot at the start, an x where a failed episode ended) and the
            last rendered frame (side by side, or stacked for a long map)

ENV is GridWorld, ObstacleAvoid or Highway (or a full id). --demonstrator is
one of the env's expert styles (default: the style of its "one" mix).

examples:
  course-il show ObstacleAvoid --demonstrator right --out right.gif
  course-il show Highway --demonstrator overtake_left --seed 4 --out highway.png
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("env", metavar="ENV", help="environment: GridWorld, ObstacleAvoid, Highway (or a full id)")
    parser.add_argument("--demonstrator", "-d", default=None, metavar="STYLE", help="expert style (default: the one-demonstrator style)")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="episode seed (default: 0)")
    parser.add_argument("--out", "-o", required=True, metavar="FILE", help="output file, .gif or .png")
    parser.add_argument("--fps", type=float, default=None, help="GIF frames per second, at most 50 (default: the env's render_fps)")
    parser.add_argument("--every", type=int, default=1, metavar="K", help="GIF: keep every K-th frame (default: 1)")
    parser.add_argument("--max-steps", type=int, default=None, metavar="T", help="stop the episode after T steps")


def _error(message: str) -> int:
    print(f"course-il show: error: {message}", file=sys.stderr)
    return 2


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    import gymnasium as gym

    from course_il.experts import make_expert, mixes, styles
    from course_il.rollout import resolve_env_id, rollout

    try:
        env_id = resolve_env_id(args.env)
        known = styles(env_id)
    except ValueError as exc:
        return _error(str(exc))
    style = args.demonstrator
    if style is None:
        one = mixes(env_id).get("one")
        style = one.styles[0] if one is not None else known[0]
    if style not in known:
        return _error(f"{env_id} has no demonstrator style {style!r}: styles are {', '.join(known)}")
    out = Path(args.out)
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".png"):
        return _error(f"--out must end in .gif or .png, got {args.out!r}")
    if args.seed < 0:
        return _error(f"--seed must be >= 0, got {args.seed}")
    if args.every < 1:
        return _error(f"--every must be at least 1, got {args.every}")
    if args.max_steps is not None and args.max_steps < 1:
        return _error(f"--max-steps must be at least 1, got {args.max_steps}")
    env = gym.make(env_id, render_mode="rgb_array")
    fps = args.fps if args.fps is not None else min(50.0, float(env.metadata.get("render_fps", 20)))
    if not 0 < fps <= 50:
        return _error(f"--fps must be in (0, 50], got {args.fps}")

    expert = make_expert(env, style)
    traj = rollout(env, expert, args.seed, max_steps=args.max_steps, render=suffix == ".gif")
    try:
        if suffix == ".gif":
            from course_il.viz import save_gif

            save_gif(traj.frames or [], out, fps=fps, every=args.every)
        else:
            _save_figure(env, traj, env.render(), out, f"{env_id.split('/')[-1]}, {style}, seed {args.seed}")
    except OSError as exc:
        return _error(f"cannot write {out}: {exc.strerror or exc}")
    finally:
        env.close()
    outcome = "success" if traj.success else "failure"
    print(f"wrote {out}: {env_id}, demonstrator {style!r}, seed {args.seed}: {len(traj)} steps, "
          f"{traj.end_reason} ({outcome}), mode {traj.mode}")
    return 0


def _save_figure(env, traj, last_frame, path, title: str) -> None:
    from matplotlib.figure import Figure

    from course_il.viz import map_aspect, plot_trajectories

    # pyplot-free: no global figure state, works without a display
    aspect, _ = map_aspect(env)
    if aspect > 2.0:  # a long course or road: map above, frame below
        aspect = min(aspect, 5.0)
        fig = Figure(figsize=(10, 2 * (0.8 * 10 / aspect + 0.9)), layout="constrained")
        ax_map, ax_frame = fig.subplots(2, 1)
    else:
        fig = Figure(figsize=(11, 4.8), layout="constrained")
        ax_map, ax_frame = fig.subplots(1, 2, width_ratios=[1.2, 1])
    plot_trajectories(env, [traj], ax=ax_map, linewidth=2.0, alpha=0.9, title=f"{title}: path")
    ax_frame.imshow(last_frame)
    ax_frame.set_axis_off()
    ax_frame.set_title(f"last frame (step {len(traj)}, {traj.end_reason})", fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
