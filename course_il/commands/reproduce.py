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

examples:
  course-il reproduce                      # reference solutions, full profile (a few minutes)
  course-il reproduce --fast               # reduced data and training (COURSE_IL_FAST=1 does the same)
  course-il reproduce --impl notebooks/    # your own implementations
  course-il reproduce --json results/claims.json
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--impl", default="solutions", metavar="DIR",
                   help="folder with the notebooks whose exercise functions are used (default: solutions)")
    p.add_argument("--out", default="results", metavar="DIR", help="where report.md and figures go (default: results)")
    p.add_argument("--fast", action="store_true", help="reduced profile: less data, training and evaluation")
    p.add_argument("--json", metavar="FILE", help="also write the claims as JSON")
    p.add_argument("--only", action="append", metavar="EXPERIMENT",
                   help="run only this experiment (repeatable): bc_mode_averaging (claims C1, C1b)")
    p.add_argument("--no-tour", action="store_true", help="skip the expert tour section")


def run(args: argparse.Namespace) -> int:
    from course_il.exercises import ExerciseLoadError
    from course_il import fast_mode
    from course_il.reproduce import EXPERIMENTS, reproduce

    if args.only:
        unknown = [o for o in args.only if o not in EXPERIMENTS]
        if unknown:
            print(f"course-il reproduce: unknown experiment {', '.join(unknown)}; known: {', '.join(EXPERIMENTS)}",
                  file=sys.stderr)
            return 2
    try:
        reproduce(impl=args.impl, out_dir=args.out, fast=args.fast or fast_mode(), json_path=args.json,
                  only=args.only, tour=not args.no_tour)
    except (FileNotFoundError, ExerciseLoadError) as exc:
        print(f"course-il reproduce: {exc}", file=sys.stderr)
        return 2
    return 0
