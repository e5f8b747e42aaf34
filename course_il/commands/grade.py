"""``course-il grade``: grade notebooks exercise by exercise, each in a sandboxed process."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HELP = "grade notebooks (a table of exercises, points and feedback; --json / --json-dir for Gradescope)"
DESCRIPTION = """\
Grade one or more notebooks. Each exercise runs in its own fresh Python process
with a time limit and a memory limit, so a crash, an endless loop or a memory
blow-up costs that exercise only. Prints a table (exercise, points, score,
status) and a total per notebook, then the full feedback for every exercise
that did not pass.

A file that cannot be graded (missing, not a notebook, not one of the
assignments) scores 0 with its error, and the others are still graded.

Gradescope reads one results.json per submission: --json FILE writes it for a
single notebook; with several notebooks use --json-dir DIR, which writes one
file per submission, named after its path below the folder the notebooks share
(submissions/alice/01_behavior_cloning.ipynb -> DIR/alice__01_behavior_cloning.json).

exit status:
  0  at least one file was graded (whatever the scores; files that could not
     be graded are reported with 0 points)
  2  bad options, no file could be graded, or the grader's expected data are
     stale (run `course-il assign`)
  3  the grader itself failed while judging an exercise ("grader error" in the
     table): a bug in the grader, reported with the results

A path that does not exist but names a notebook of the current folder (typing
notebooks/01_behavior_cloning.ipynb in a terminal already in notebooks/) grades
that notebook, with a note.

examples:
  course-il grade notebooks/01_behavior_cloning.ipynb
  course-il grade 01_behavior_cloning.ipynb           # from a terminal in notebooks/
  course-il grade alice.ipynb --json results.json
  course-il grade submissions/*/01_behavior_cloning.ipynb --json-dir results/
  course-il grade --list
"""

EXIT_NOTHING_GRADED = 2
EXIT_GRADER_ERROR = 3


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from autograder.grading import DEFAULT_MEMORY_MB, DEFAULT_TIMEOUT

    parser.add_argument("notebooks", nargs="*", type=Path, metavar="NOTEBOOK", help="notebook files (.ipynb) to grade")
    parser.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT, metavar="S",
                        help=f"wall-clock seconds per exercise (default {DEFAULT_TIMEOUT:g})")
    parser.add_argument("--memory-mb", type=int, default=DEFAULT_MEMORY_MB, metavar="N",
                        help=f"address-space limit per exercise in MB, 0 for none (default {DEFAULT_MEMORY_MB})")
    parser.add_argument("--json", type=Path, default=None, metavar="FILE",
                        help="write Gradescope's results.json for the one notebook graded to FILE")
    parser.add_argument("--json-dir", type=Path, default=None, metavar="DIR",
                        help="write one Gradescope results file per notebook into DIR "
                             "(submissions/alice/NN.ipynb -> DIR/alice__NN.json)")
    parser.add_argument("--exercise", action="append", default=None, metavar="ID",
                        help="grade only this exercise (e.g. 01.fit); may be repeated")
    parser.add_argument("--list", action="store_true", help="print the exercise contract (id, notebook, function, points)")


def contract_table(notebook: str | None = None) -> str:
    """The exercise contract as a table: id, notebook, function, points, nbgrader test cell, and the
    auto-graded points per notebook."""
    from autograder import contract
    from course_il.evaluate import format_table

    rows = [{"id": ex.id, "notebook": ex.notebook, "function": ex.function, "points": float(ex.points),
             "nbgrader cell": ex.grade_id} for ex in contract.exercises(notebook)]
    table = format_table(rows, ["id", "notebook", "function", "points", "nbgrader cell"], formats={"points": "g"})
    totals = [f"{nb}: {contract.total_points(nb):g} points auto-graded" for nb in ([notebook] if notebook else contract.NOTEBOOKS)]
    return "\n".join([table, *totals])


def resolve_notebook(path: Path, cwd: Path | None = None) -> tuple[Path, str | None]:
    """The file to grade for the path typed, and a note when it is not that path.

    ``notebooks/01_behavior_cloning.ipynb`` typed in a terminal that is already in
    ``notebooks/`` (the notebook's own instruction, from a Jupyter terminal) grades
    ``./01_behavior_cloning.ipynb``. A path that exists is always taken as it is.
    """
    cwd = cwd or Path.cwd()
    if path.exists() or path.is_absolute() or len(path.parts) < 2:
        return path, None
    # drop leading folders the current folder already is inside of: notebooks/x.ipynb from notebooks/
    for k in range(1, len(path.parts)):
        head, rest = path.parts[:k], Path(*path.parts[k:])
        if cwd.parts[-k:] == head and (cwd / rest).exists():
            return rest, f"note: you are in {'/'.join(head)}/ already: grading {rest}"
    return path, None


def _missing_hint(path: Path, cwd: Path | None = None) -> str:
    """A command that works from here, when a notebook of that name lies nearby."""
    cwd = cwd or Path.cwd()
    if path.exists():
        return ""
    found = [p for p in [cwd / path.name, *sorted(cwd.glob(f"*/{path.name}"))] if p.is_file()]
    if not found:
        return ""
    rel = found[0].relative_to(cwd)
    return f" (from this folder: course-il grade {rel})"


def _usage(message: str) -> int:
    print(f"course-il grade: {message}", file=sys.stderr)
    return EXIT_NOTHING_GRADED


def run(args: argparse.Namespace) -> int:
    from autograder import contract
    from autograder.grading import (GradingError, StaleExpectedError, format_result, grade_notebook,
                                   results_file_names, ungradable, write_gradescope)

    if args.list:
        print(contract_table())
        return 0
    if not args.notebooks:
        return _usage("give one or more notebook files, e.g. notebooks/01_behavior_cloning.ipynb "
                      "(or --list for the exercises)")
    if args.timeout <= 0:
        return _usage(f"--timeout must be > 0 seconds, got {args.timeout:g}")
    if args.memory_mb < 0:
        return _usage(f"--memory-mb must be >= 0 (0: no limit), got {args.memory_mb}")
    if args.exercise:
        known = {ex.id for ex in contract.exercises()}
        unknown = [e for e in args.exercise if e not in known]
        if unknown:
            return _usage(f"unknown exercise {', '.join(unknown)}; see course-il grade --list")
    if args.json is not None and args.json_dir is not None:
        return _usage("give --json FILE (one notebook) or --json-dir DIR (one file per notebook), not both")
    if args.json is not None and len(args.notebooks) > 1:
        return _usage(f"--json writes the results.json of one submission, but {len(args.notebooks)} notebooks were "
                      "given: use --json-dir DIR for one results file per notebook")
    resolved = [resolve_notebook(p) for p in args.notebooks]
    names: dict[Path, str] = {}
    if args.json_dir is not None:
        try:
            names = results_file_names([p for p, _ in resolved])
        except ValueError as exc:
            return _usage(str(exc))

    results = []
    for path, note in resolved:
        if note:
            print(note)
        try:
            result = grade_notebook(path, timeout=args.timeout, memory_mb=args.memory_mb or None,
                                    exercise_ids=args.exercise)
        except StaleExpectedError as exc:  # the grader's fault, the same for every file: stop, write nothing
            print(f"course-il grade: the grader cannot grade anything: {exc}", file=sys.stderr)
            return EXIT_NOTHING_GRADED
        except GradingError as exc:
            # said once, on stderr; the results files still record it with 0 points
            print(f"course-il grade: {path}: {exc}{_missing_hint(path)}", file=sys.stderr)
            result = ungradable(path, str(exc), args.exercise)
            results.append(result)
            continue
        print(format_result(result))
        print()
        results.append(result)
    graded = [r for r in results if r.error is None]
    if len(results) > 1:
        total = sum(r.score for r in results)
        best = sum(r.max_score for r in results)
        failed = len(results) - len(graded)
        print(f"{len(results)} notebooks: {total:g} / {best:g} points"
              + (f"; {failed} could not be graded (0 points)" if failed else ""))
    if args.json is not None:
        print(f"wrote {write_gradescope(results[0], args.json)}")
    if args.json_dir is not None:
        for result in results:
            write_gradescope(result, args.json_dir / names[result.path])
        print(f"wrote {len(results)} results files to {args.json_dir}")
    if not graded:
        print("course-il grade: no file could be graded", file=sys.stderr)
        return EXIT_NOTHING_GRADED
    bugs = [(r.path, e) for r in results for e in r.grader_errors]
    if bugs:
        print(f"course-il grade: the grader failed while judging {len(bugs)} exercise(s) "
              f"({', '.join(f'{p.name}: {e.exercise.id}' for p, e in bugs)}): a bug in the grader, "
              "not in the submissions", file=sys.stderr)
        return EXIT_GRADER_ERROR
    return 0
