"""``course-il assign``: the student release and the expected data, generated from ``solutions/``."""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

HELP = "generate the student release (notebooks/) and the autograder's expected data from solutions/"
DESCRIPTION = """\
Generate the student release from the solution notebooks with nbgrader, and the
reference data the autograder compares with.

For each solutions/NN_name.ipynb this builds a temporary nbgrader course
directory (one assignment per notebook, named NN_name), runs
`nbgrader generate_assignment`, and writes the release to notebooks/NN_name.ipynb
(solutions and hidden tests removed, outputs cleared, nbgrader metadata and
checksums kept). It then runs the autograder's probes on the solutions and
writes autograder/expected/NN_name.json. The output is deterministic.

--course-dir DIR keeps the nbgrader course directory in DIR instead of a
temporary folder, ready for `nbgrader autograde ... --course-dir DIR`: the
kit's nbgrader_config.py (written once; an edited one is kept), source/ (copies
of solutions/), release/ (the same notebooks as notebooks/) and gradebook.db.

The expected data go to ./autograder/expected when that folder exists in the
current directory (a checkout of the repository), else to the installed
autograder package's expected/ folder; --expected DIR overrides both.

--check regenerates everything into a temporary folder and fails (exit 1) if
anything differs from the committed notebooks/ and expected data (numbers in
the expected data are compared to 1e-5 relative), or if notebooks/ contains a
solution or hidden-test marker. It says which folders it compared. CI runs it.

examples:
  course-il assign
  course-il assign --check
  course-il assign --course-dir ../il-course      # and keep an nbgrader course directory there
  course-il assign --solutions solutions --out release/
"""


def _repo_default(name: str) -> Path:
    return Path.cwd() / name


def default_expected_dir() -> Path:
    """``./autograder/expected`` when the current directory is a checkout of the repository,
    else the installed ``autograder`` package's ``expected`` folder."""
    from autograder.core import EXPECTED_DIR

    local = Path.cwd() / "autograder" / "expected"
    return local if local.is_dir() else EXPECTED_DIR


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--solutions", type=Path, default=None, metavar="DIR",
                        help="folder of the nbgrader source notebooks (default: ./solutions)")
    parser.add_argument("--out", type=Path, default=None, metavar="DIR",
                        help="folder for the student release (default: ./notebooks)")
    parser.add_argument("--expected", type=Path, default=None, metavar="DIR",
                        help="folder for the expected data (default: ./autograder/expected if it exists, "
                             "else the installed autograder package's)")
    parser.add_argument("--course-dir", type=Path, default=None, metavar="DIR",
                        help="keep the nbgrader course directory (config, source/, release/, gradebook) in DIR")
    parser.add_argument("--check", action="store_true",
                        help="regenerate into a temporary folder and fail on any difference or leaked marker")


def run(args: argparse.Namespace) -> int:
    import importlib.util

    if importlib.util.find_spec("nbgrader") is None:
        print("course-il assign: nbgrader is not installed; it is an instructor tool: "
              "pip install 'course_il[instructor]' (or pip install nbgrader)", file=sys.stderr)
        return 2
    from autograder.grading.release import (ReleaseError, build_release, compare_trees, compute_expected,
                                           marker_problems)

    solutions = args.solutions or _repo_default("solutions")
    out = args.out or _repo_default("notebooks")
    expected = args.expected or default_expected_dir()
    try:
        if not args.check:
            written = build_release(solutions, out, course_dir=args.course_dir)
            written += compute_expected(solutions, expected)
            for path in written:
                print(f"wrote {path}")
            leaks = marker_problems(out)
            if leaks:
                print("\n".join(leaks), file=sys.stderr)
                return 1
            return 0
        with tempfile.TemporaryDirectory(prefix="course_il_assign_check_") as tmp:
            fresh_nb = build_release(solutions, Path(tmp) / "notebooks")
            fresh_exp = compute_expected(solutions, Path(tmp) / "expected")
            problems = marker_problems(out) if out.is_dir() else [f"{out}: the release folder does not exist"]
            problems += compare_trees({f"{out.name}/{p.name}": p for p in fresh_nb},
                                      {f"{out.name}/{p.name}": p for p in sorted(out.glob("*.ipynb"))})
            problems += compare_trees({f"expected/{p.name}": p for p in fresh_exp},
                                      {f"expected/{p.name}": p for p in sorted(Path(expected).glob("*.json"))})
    except ReleaseError as exc:
        print(f"course-il assign: {exc}", file=sys.stderr)
        return 2
    compared = f"compared {out}/ and {expected}/ with what {solutions}/ generate"
    if problems:
        print(f"course-il assign --check: {compared}: they differ:", file=sys.stderr)
        for line in problems:
            print(f"  - {line}", file=sys.stderr)
        print("run `course-il assign` and commit notebooks/ and autograder/expected/", file=sys.stderr)
        return 1
    print(f"course-il assign --check: {compared}: up to date")
    return 0
