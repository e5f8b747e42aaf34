"""``course-il grade``: grade notebooks exercise by exercise, each in a sandboxed process.

The front end only: it declares the options (``autograder.grading.options``) and
hands the files to ``autograder.grading.batch.grade_files``."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "grade notebooks (a table of exercises, points and feedback; --json / --json-dir for Gradescope)"
DESCRIPTION = """\
Grade one or more notebooks. Each exercise runs in its own process (on Linux
forked from one that imported torch and the kit once) with a time limit and a
memory limit, and nothing it starts outlives it, so a crash, an endless loop or
a memory blow-up costs that exercise only. The time limit is the exercise's own
(--list shows it: 60 s for most, 120 s for 04.diffusion_integration, which
trains a policy), enough for a correct solution on a machine several times
slower than a laptop; --timeout S gives every exercise S seconds instead,
--timeout ID=S one exercise. Prints a table (exercise, points, score, status)
and a total per notebook, then the full feedback for every exercise that did
not pass.

A file that cannot be graded (missing, not a notebook, not one of the
assignments) scores 0 with its error, and the others are still graded.

Gradescope reads one results.json per submission: --json FILE writes it for a
single notebook; with several notebooks use --json-dir DIR, which writes one
file per submission, named after its path below the folder the notebooks share
(submissions/alice/01_behavior_cloning.ipynb -> DIR/alice__01_behavior_cloning.json).

A class at once: quote the pattern ('submissions/*/01_behavior_cloning.ipynb',
expanded here, so it works without a shell and on Windows; ** recurses), give
--jobs N to grade N notebooks at a time in worker processes (a progress bar on
stderr; each exercise still in its own sandboxed process), and --csv FILE for
the grade book: one row per student and exercise (student, path, notebook,
exercise, points, max_points, status, summary, sha256, graded_at, salt (the
probe salt of --reference); the student is the part of the path that differs
between submissions, e.g. the folder name).
Rows are appended as each submission finishes, so an interrupted batch (Ctrl-C,
a killed process, a reboot) loses at most the submissions in flight: run the
same command again and it grades only the submissions that FILE does not hold
yet with the same content (sha256); --force grades them all again. A
submission whose grading fails in any way (it cannot be read, the grader
raises, its worker process dies) gets rows with status "error" and the reason;
the batch goes on.

exit status:
  0  at least one file was graded, or is in the --csv grade book already
     (whatever the scores; files that could not be graded are reported with
     0 points)
  2  bad options, no file could be graded, or the grader's expected data are
     stale (run `course-il assign`)
  3  the grader itself failed while judging an exercise ("grader error" in the
     table) or grading a file: a bug in the grader, reported with the results
  130  interrupted (Ctrl-C): the --csv rows written so far stay; rerun to go on

A path that does not exist but names a notebook of the current folder (typing
notebooks/01_behavior_cloning.ipynb in a terminal already in notebooks/) grades
that notebook, with a note.

examples:
  course-il grade notebooks/01_behavior_cloning.ipynb
  course-il grade 01_behavior_cloning.ipynb           # from a terminal in notebooks/
  course-il grade alice.ipynb --json results.json
  course-il grade submissions/*/01_behavior_cloning.ipynb --json-dir results/
  course-il grade 'submissions/*/01_behavior_cloning.ipynb' --jobs 2 --csv grades.csv
  course-il grade --list
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from autograder.grading.options import add_option

    parser.add_argument("notebooks", nargs="*", type=Path, metavar="NOTEBOOK", help="notebook files (.ipynb) to grade")
    add_option(parser, "timeout")
    add_option(parser, "memory-mb")
    parser.add_argument("--json", type=Path, default=None, metavar="FILE",
                        help="write Gradescope's results.json for the one notebook graded to FILE")
    parser.add_argument("--json-dir", type=Path, default=None, metavar="DIR",
                        help="write one Gradescope results file per notebook into DIR "
                             "(submissions/alice/NN.ipynb -> DIR/alice__NN.json)")
    add_option(parser, "exercise")
    add_option(parser, "jobs")
    parser.add_argument("--csv", type=Path, default=None, metavar="FILE",
                        help="the grade book: one row per student and exercise, appended as each submission "
                             "finishes; a rerun skips the submissions FILE holds with the same sha256")
    parser.add_argument("--force", action="store_true",
                        help="with --csv: grade again the submissions FILE already holds")
    add_option(parser, "reference")
    add_option(parser, "salt")
    parser.add_argument("--list", action="store_true",
                        help="print the exercise contract (id, notebook, function, points, timeout)")


def contract_table(notebook: str | None = None) -> str:
    """The exercise contract as a table: id, notebook, function, points, timeout (the exercise's own
    wall-clock seconds, which ``--timeout`` overrides), nbgrader test cell, and the auto-graded points per
    notebook."""
    from autograder import contract
    from course_il.evaluate import format_table

    rows = [{"id": ex.id, "notebook": ex.notebook, "function": ex.function, "points": float(ex.points),
             "timeout (s)": float(ex.timeout), "nbgrader cell": ex.grade_id} for ex in contract.exercises(notebook)]
    table = format_table(rows, ["id", "notebook", "function", "points", "timeout (s)", "nbgrader cell"],
                         formats={"points": "g", "timeout (s)": "g"})
    totals = [f"{nb}: {contract.total_points(nb):g} points auto-graded" for nb in ([notebook] if notebook else contract.NOTEBOOKS)]
    return "\n".join([table, *totals])


def run(args: argparse.Namespace) -> int:
    from autograder.grading.batch import grade_files, usage
    from autograder.grading.options import GradeOptions

    if args.list:
        print(contract_table())
        return 0
    if not args.notebooks:
        return usage("give one or more notebook files, e.g. notebooks/01_behavior_cloning.ipynb "
                      "(or --list for the exercises)")
    try:
        options = GradeOptions.from_args(args)
    except ValueError as exc:
        return usage(str(exc))
    return grade_files(args.notebooks, options, json_path=args.json, json_dir=args.json_dir, csv_path=args.csv,
                       force=args.force)
