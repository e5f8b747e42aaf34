"""``course-il grade``: grade notebooks exercise by exercise, each in a sandboxed process."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "grade notebooks (a table of exercises, points and feedback; --json for Gradescope)"
DESCRIPTION = """\
Grade one or more notebooks. Each exercise runs in its own fresh Python process
with a time limit and a memory limit, so a crash, an endless loop or a memory
blow-up costs that exercise only. Prints a table (exercise, points, score,
status) and a total per notebook, then the full feedback for every exercise
that did not pass. A low score still exits 0; the exit status is non-zero only
when the grader itself cannot work (e.g. a file that is not a notebook: 2).

examples:
  course-il grade notebooks/01_behavior_cloning.ipynb
  course-il grade submissions/*/01_behavior_cloning.ipynb --json results.json
  course-il grade --list
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from course_il.grading import DEFAULT_MEMORY_MB, DEFAULT_TIMEOUT

    parser.add_argument("notebooks", nargs="*", type=Path, metavar="NOTEBOOK", help="notebook files (.ipynb) to grade")
    parser.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT, metavar="S",
                        help=f"wall-clock seconds per exercise (default {DEFAULT_TIMEOUT:g})")
    parser.add_argument("--memory-mb", type=int, default=DEFAULT_MEMORY_MB, metavar="N",
                        help=f"address-space limit per exercise in MB, 0 for none (default {DEFAULT_MEMORY_MB})")
    parser.add_argument("--json", type=Path, default=None, metavar="FILE",
                        help="also write Gradescope's results.json schema to FILE")
    parser.add_argument("--exercise", action="append", default=None, metavar="ID",
                        help="grade only this exercise (e.g. 01.fit); may be repeated")
    parser.add_argument("--list", action="store_true", help="print the exercise contract (id, notebook, function, points)")


def run(args: argparse.Namespace) -> int:
    from autograder import contract
    from course_il.grading import GradingError, format_result, grade_notebook, write_gradescope

    if args.list:
        print(contract.format_table())
        return 0
    if not args.notebooks:
        print("course-il grade: give one or more notebook files, e.g. notebooks/01_behavior_cloning.ipynb "
              "(or --list for the exercises)", file=sys.stderr)
        return 2
    if args.timeout <= 0:
        print(f"course-il grade: --timeout must be > 0 seconds, got {args.timeout:g}", file=sys.stderr)
        return 2
    if args.memory_mb < 0:
        print(f"course-il grade: --memory-mb must be >= 0, got {args.memory_mb}", file=sys.stderr)
        return 2
    if args.exercise:
        known = {ex.id for ex in contract.exercises()}
        unknown = [e for e in args.exercise if e not in known]
        if unknown:
            print(f"course-il grade: unknown exercise {', '.join(unknown)}; see course-il grade --list", file=sys.stderr)
            return 2
    results = []
    for path in args.notebooks:
        try:
            result = grade_notebook(path, timeout=args.timeout, memory_mb=args.memory_mb or None,
                                    exercise_ids=args.exercise)
        except GradingError as exc:
            print(f"course-il grade: {exc}", file=sys.stderr)
            return 2
        print(format_result(result))
        print()
        results.append(result)
    if len(results) > 1:
        total = sum(r.score for r in results)
        best = sum(r.max_score for r in results)
        print(f"{len(results)} notebooks: {total:g} / {best:g} points")
    if args.json is not None:
        print(f"wrote {write_gradescope(results, args.json)}")
    return 0
