"""``course-il gradescope-bundle``: the autograder zip of one assignment, for Gradescope."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

HELP = "write the Gradescope autograder zip of one assignment (setup.sh, run_autograder, the kit, the reference)"
DESCRIPTION = """\
Write the zip to upload as a Gradescope programming assignment's autograder.
NOTEBOOK is an assignment (01_behavior_cloning, or just 01) or a release
notebook file (notebooks/01_behavior_cloning.ipynb).

The zip holds setup.sh (run once by Gradescope, as root: installs torch, then
the kit from the wheel inside the zip, into /autograder/venv, and moves the
reference notebook to /autograder/reference, readable by root only),
run_autograder (run for every submission: grades its one notebook with
`course-il grade --reference /autograder/reference` and writes
/autograder/results/results.json), the kit's wheel (built here, offline, from
this checkout; no solutions inside) and the solution notebook of the
assignment.

Students' code runs as an unprivileged user that cannot read the reference
(the --reference path of course-il grade). A submission with no notebook,
several notebooks or another assignment's notebook gets a 0-point result that
says so. Each exercise keeps its own timeout (`course-il grade --list`),
lowered in proportion where a submission whose every exercise times out would
not finish well inside Gradescope's 10 minutes (never below twice what a
correct solution takes); the command prints that worst case. Give the autograder at least 2 GB of memory
(Gradescope's autograder settings).

torch: TORCH_SPEC (default torch==2.13.0, as the Makefile) and TORCH_INDEX
(default the CPU-only index; empty for PyPI) from the environment or the
options; setup.sh reads the same variables again when Gradescope runs it.

examples:
  course-il gradescope-bundle 01_behavior_cloning -o bundle.zip
  course-il gradescope-bundle notebooks/02_gaussian_mixtures.ipynb -o 02.zip --timeout 45
  TORCH_SPEC="torch==2.5.1" course-il gradescope-bundle 01 -o bundle.zip
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from autograder.grading.options import add_option
    from autograder.limits import DEFAULT_MEMORY_MB

    parser.add_argument("notebook", metavar="NOTEBOOK", help="an assignment (01_behavior_cloning, 01) or its notebook")
    parser.add_argument("-o", "--out", type=Path, required=True, metavar="ZIP", help="the zip to write")
    add_option(parser, "timeout", action="store", type=float,  # one number: bundle_timeouts fits the others
               help="seconds for every exercise (default: each exercise's own, lowered to fit Gradescope's "
                    "10 minutes)")
    add_option(parser, "memory-mb", help=f"address-space limit per exercise in MB (default {DEFAULT_MEMORY_MB})")
    parser.add_argument("--solutions", type=Path, default=None, metavar="DIR",
                        help="the folder of the solution notebooks (default: solutions/ of this checkout)")
    parser.add_argument("--wheel", type=Path, default=None, metavar="WHL",
                        help="the kit's wheel to ship (default: built from this checkout)")
    parser.add_argument("--torch-spec", default=os.environ.get("TORCH_SPEC") or None, metavar="REQ",
                        help="torch requirement setup.sh installs (default $TORCH_SPEC, else torch==2.13.0)")
    parser.add_argument("--torch-index", default=os.environ.get("TORCH_INDEX"), metavar="URL",
                        help="pip index for torch (default $TORCH_INDEX, else the CPU-only index; '' for PyPI)")


def run(args: argparse.Namespace) -> int:
    from autograder.grading.gradescope import (DEFAULT_TORCH_INDEX, DEFAULT_TORCH_SPEC, GRADESCOPE_LIMIT_SECONDS,
                                               RUN_BUDGET_SECONDS, BundleError, write_bundle)
    from autograder.grading.options import GradeOptions

    try:
        options = GradeOptions.from_args(args)
    except ValueError as exc:
        print(f"course-il gradescope-bundle: {exc}", file=sys.stderr)
        return 2
    try:
        bundle = write_bundle(args.notebook, args.out, timeout=options.timeout, memory_mb=options.memory_mb,
                              torch_spec=args.torch_spec or DEFAULT_TORCH_SPEC,
                              torch_index=DEFAULT_TORCH_INDEX if args.torch_index is None else args.torch_index,
                              solutions=args.solutions, wheel=args.wheel)
    except BundleError as exc:
        print(f"course-il gradescope-bundle: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {bundle.path}: {bundle.notebook}, {bundle.wheel}")
    print(f"{bundle.exercises} exercises, at most {bundle.timeout:g} s each: a run takes at most about "
          f"{bundle.worst_case_seconds:.0f} s (run_autograder stops at {RUN_BUDGET_SECONDS:.0f} s, "
          f"Gradescope at {GRADESCOPE_LIMIT_SECONDS:.0f} s)")
    return 0
