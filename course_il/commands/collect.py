"""``course-il collect``: expert demonstrations -> a dataset file."""

from __future__ import annotations

import argparse
import sys

HELP = "collect expert demonstrations into a dataset file (.npz)"
DESCRIPTION = """\
Roll out the scripted experts of an environment and save their transitions as
a dataset (observations, actions, episode boundaries and metadata: env,
demonstrators, seeds, per-episode style / mode / success) that
course_il.data.Dataset.load reads back.

ENV is GridWorld, ObstacleAvoid or Highway (or a full id such as
course_il/ObstacleAvoid-v0). --demonstrators takes a named mix of the env
("one" = one demonstrator, "many" = several, drawn per episode) or styles with
optional weights: "left", "left,right" (equal shares), "left:0.7,right:0.3".

examples:
  course-il collect ObstacleAvoid --demonstrators many --episodes 200 --out demos/many.npz
  course-il collect GridWorld --demonstrators left --episodes 50 --out grid_left.npz --seed 3
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("env", metavar="ENV", help="environment: GridWorld, ObstacleAvoid, Highway (or a full id)")
    parser.add_argument(
        "--demonstrators",
        "-d",
        default="one",
        metavar="MIX",
        help='a mix name ("one", "many") or styles, e.g. "left", "left,right", "left:0.7,right:0.3" (default: one)',
    )
    parser.add_argument("--episodes", "-n", type=int, default=100, metavar="N", help="number of episodes (default: 100)")
    parser.add_argument("--out", "-o", required=True, metavar="FILE.npz", help="where to write the dataset")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the styles and episode starts (default: 0)")
    parser.add_argument("--only-success", action="store_true", help="keep only episodes that reached the goal")
    parser.add_argument("--quiet", "-q", action="store_true", help="no progress bar")


def _error(message: str) -> int:
    print(f"course-il collect: error: {message}", file=sys.stderr)
    return 2


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from course_il.data import collect_demos, resolve_demonstrators
    from course_il.experts import mixes
    from course_il.rollout import resolve_env_id

    try:
        env_id = resolve_env_id(args.env)
        demos = resolve_demonstrators(env_id, args.demonstrators)
    except ValueError as exc:
        return _error(str(exc))
    if args.episodes < 1:
        return _error(f"--episodes must be at least 1, got {args.episodes}")
    if args.seed < 0:
        return _error(f"--seed must be >= 0, got {args.seed}")
    out = Path(args.out)
    if out.suffix != ".npz":
        return _error(f"--out must be a .npz file, got {args.out!r} (e.g. --out demos.npz)")

    dataset = collect_demos(env_id, demos, args.episodes, seed=args.seed, progress=False if args.quiet else None,
                            only_success=args.only_success)
    try:
        dataset.save(out)
    except OSError as exc:
        return _error(f"cannot write {out}: {exc.strerror or exc}")

    name = args.demonstrators.strip()
    who = f"{name} ({demos.describe()})" if name in mixes(env_id) and name != demos.describe() else demos.describe()
    modes = ", ".join(f"{m} {c}" for m, c in sorted(dataset.mode_counts().items()))
    rate = dataset.success_rate() or 0.0
    print(
        f"collected {dataset.n_episodes} episodes ({len(dataset):,} transitions) of {env_id} from {who}: "
        f"success {100 * rate:.1f}%, modes {modes} -> {out}"
    )
    return 0
