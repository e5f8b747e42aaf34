"""course-il reproduce: the lecture's experiments -> claims table, report and figures."""

from __future__ import annotations

import argparse
import sys

HELP = "run the lecture's experiments and check its claims (the main job; make demo)"
DESCRIPTION = """\
Run the lecture's experiments with the exercise implementations of a folder of
notebooks (the reference solutions by default, or a student's notebooks) and
check each claim: a table in the terminal, results/report.md with figures, and
optionally JSON.

Three profiles: the default one (make demo) holds every claim on three training
seeds in one sitting; --full is the report's, on five seeds; --fast is a quick
look whose numbers point the way without reaching every threshold (its table
says "indicative (fast profile)" there). The experiments run side by side in
--jobs worker processes (default: one per CPU core, at most 2), one torch thread
each; the run ends with the seconds each experiment took.

examples:
  course-il reproduce                      # solutions/ (or notebooks/ without it), default profile
  course-il reproduce --full               # the report's profile: five seeds
  course-il reproduce --seeds 10,11,12,13,14   # the same claims on training seeds nobody tuned on
  course-il reproduce --fast               # reduced data and training (COURSE_IL_FAST=1 does the same)
  course-il reproduce --impl notebooks/    # your own implementations
  course-il reproduce --json results/claims.json
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--impl", default=None, metavar="DIR",
                   help="folder with the notebooks whose exercise functions are used "
                        "(default: solutions/ if it exists, else notebooks/)")
    p.add_argument("--seeds", type=_seeds, default=None, metavar="S,S,...",
                   help="training seeds to run every experiment on (default: the profile's, 0-4 in full)")
    p.add_argument("--out", default="results", metavar="DIR", help="where report.md and figures go (default: results)")
    size = p.add_mutually_exclusive_group()
    size.add_argument("--fast", action="store_true", help="fast profile: less data, training and evaluation (a quick look)")
    size.add_argument("--full", action="store_true", help="full profile: the report's, five training seeds")
    p.add_argument("--jobs", type=_jobs, default=None, metavar="N",
                   help="worker processes running experiments side by side (default: CPU cores, at most 2)")
    p.add_argument("--json", metavar="FILE", help="also write the claims as JSON")
    p.add_argument("--only", action="append", metavar="EXPERIMENT",
                   help="run only this experiment (repeatable); see the list with --list")
    p.add_argument("--list", action="store_true", help="list the experiments and their claims, then exit")
    p.add_argument("--no-tour", action="store_true", help="skip the expert tour section")


def _jobs(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"--jobs takes a whole number >= 1 (e.g. 2), got {text!r}")
    return n


def _seeds(text: str) -> tuple[int, ...]:
    try:
        seeds = tuple(int(s) for s in text.split(",") if s.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seeds takes integers separated by commas (e.g. 10,11,12,13,14), got {text!r}")
    if not seeds or any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"--seeds needs distinct integers >= 0 (e.g. 10,11,12,13,14), got {text!r}")
    return seeds


def run(args: argparse.Namespace) -> int:
    from course_il.exercises import ExerciseLoadError
    from course_il import fast_mode
    from course_il.reproduce import TOUR, registry, reproduce

    experiments, claims, _ = registry()
    if args.list:
        for name in experiments:
            print(f"{name:24s} {', '.join(claims[name])}")
        return 0
    if args.only:
        unknown = [o for o in args.only if o not in experiments and o != TOUR]
        if unknown:
            print(f"course-il reproduce: unknown experiment {', '.join(unknown)}; known: {TOUR}, {', '.join(experiments)}",
                  file=sys.stderr)
            return 2
    try:
        import os

        kind = "fast" if args.fast or fast_mode() else "full" if args.full else "default"
        jobs = args.jobs or max(1, min(2, os.cpu_count() or 1))
        reproduce(impl=args.impl, out_dir=args.out, profile_name=kind, json_path=args.json,
                  only=args.only, tour=not args.no_tour, seeds=args.seeds, jobs=jobs)
    except (FileNotFoundError, ExerciseLoadError) as exc:
        print(f"course-il reproduce: {exc}", file=sys.stderr)
        return 2
    return 0
