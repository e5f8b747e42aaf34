"""``course-il collect``: expert demonstrations -> a dataset file."""

from __future__ import annotations

import argparse
import sys

HELP = "collect expert demonstrations into a dataset file (.npz) or a Minari dataset"
DESCRIPTION = """\
Roll out the scripted experts of an environment and save their transitions as
a dataset (observations, actions, episode boundaries and metadata: env,
demonstrators, seeds, per-episode style / mode / success) that
course_il.data.Dataset.load reads back.

--format minari writes a Minari dataset instead (Farama's offline-data format,
with the env spec, so minari.load_dataset(ID).recover_environment() makes the
env again): --out is then a Minari dataset id such as
course_il/obstacleavoid/many-v0, stored under $MINARI_DATASETS_PATH (default
~/.minari/datasets); course_il.data.Dataset.from_minari(ID) reads it back.
It needs the minari extra: pip install 'course_il[minari]'.

ENV is GridWorld, ObstacleAvoid or Highway (or a full id such as
course_il/ObstacleAvoid-v0). --demonstrators takes a named mix of the env
("one" = one demonstrator, "many" = several, drawn per episode) or styles with
optional weights: "left", "left,right" (equal shares), "left:0.7,right:0.3".

examples:
  course-il collect ObstacleAvoid --demonstrators many --episodes 200 --out demos/many.npz
  course-il collect GridWorld --demonstrators left --episodes 50 --out grid_left.npz --seed 3
  course-il collect PushT --demonstrators many --episodes 50 --format minari --out course_il/pusht/many-v0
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
    parser.add_argument("--out", "-o", required=True, metavar="FILE.npz|ID",
                        help="where to write the dataset: a .npz file, or with --format minari a Minari dataset id")
    parser.add_argument("--format", choices=("npz", "minari"), default="npz",
                        help="npz: one file, no extra package (default); minari: a Minari dataset (the minari extra)")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the styles and episode starts (default: 0)")
    parser.add_argument("--only-success", action="store_true", help="keep only episodes that reached the goal")
    parser.add_argument("--quiet", "-q", action="store_true", help="no progress bar")


def _error(message: str) -> int:
    print(f"course-il collect: error: {message}", file=sys.stderr)
    return 2


def name_of(args: argparse.Namespace) -> str:
    """A dataset name from --demonstrators, for the example id in an error message."""
    return "".join(c if c.isalnum() else "-" for c in args.demonstrators.strip()) or "demos"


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
    if args.format == "npz" and out.suffix != ".npz":
        return _error(f"--out must be a .npz file, got {args.out!r} (e.g. --out demos.npz; "
                      f"a Minari dataset id needs --format minari)")
    if args.format == "minari":
        from course_il.data import MINARI_HINT, DatasetError

        try:
            import minari
        except ImportError:
            return _error(f"--format minari needs the minari package: {MINARI_HINT}")
        if args.out.endswith(".npz") or args.out.strip() != args.out or not args.out:
            return _error(f"with --format minari, --out is a Minari dataset id such as "
                          f"course_il/{env_id.split('/')[-1].removesuffix('-v0').lower()}/{name_of(args)}-v0, "
                          f"got {args.out!r}")
        if args.out in minari.list_local_datasets():
            return _error(f"a Minari dataset {args.out!r} already exists (Minari never overwrites one): "
                          f"pick another id or version, or `minari delete {args.out}`")

    dataset = collect_demos(env_id, demos, args.episodes, seed=args.seed, progress=False if args.quiet else None,
                            only_success=args.only_success)
    if args.format == "minari":
        try:
            dataset.to_minari(args.out)
        except (DatasetError, ValueError) as exc:
            return _error(str(exc))
        except OSError as exc:
            return _error(f"cannot write Minari dataset {args.out}: {exc.strerror or exc}")
    else:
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
        f"success {100 * rate:.1f}%, modes {modes} -> {out if args.format == 'npz' else 'Minari dataset ' + args.out}"
    )
    return 0
