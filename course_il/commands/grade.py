"""``course-il grade``: grade notebooks exercise by exercise, each in a sandboxed process."""

from __future__ import annotations

import argparse
import sys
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

EXIT_NOTHING_GRADED = 2
EXIT_GRADER_ERROR = 3
EXIT_INTERRUPTED = 130


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from autograder.grading import DEFAULT_MEMORY_MB, DEFAULT_TIMEOUT

    parser.add_argument("notebooks", nargs="*", type=Path, metavar="NOTEBOOK", help="notebook files (.ipynb) to grade")
    parser.add_argument("--timeout", action="append", default=None, metavar="S",
                        help="wall-clock seconds per exercise: S overrides every exercise's own time limit, ID=S "
                             "(e.g. 04.diffusion_integration=300) that exercise's only; may be repeated (default: "
                             f"each exercise's own, shown by --list: {DEFAULT_TIMEOUT:g} s, more for the "
                             "integration checks that train longer)")
    parser.add_argument("--memory-mb", type=int, default=DEFAULT_MEMORY_MB, metavar="N",
                        help=f"address-space limit per exercise in MB, 0 for none (default {DEFAULT_MEMORY_MB})")
    parser.add_argument("--json", type=Path, default=None, metavar="FILE",
                        help="write Gradescope's results.json for the one notebook graded to FILE")
    parser.add_argument("--json-dir", type=Path, default=None, metavar="DIR",
                        help="write one Gradescope results file per notebook into DIR "
                             "(submissions/alice/NN.ipynb -> DIR/alice__NN.json)")
    parser.add_argument("--exercise", action="append", default=None, metavar="ID",
                        help="grade only this exercise (e.g. 01.fit); may be repeated")
    parser.add_argument("--jobs", "-j", type=int, default=None, metavar="N",
                        help="grade N notebooks at a time, each in a worker process (default: one at a time, "
                             "in this process)")
    parser.add_argument("--csv", type=Path, default=None, metavar="FILE",
                        help="the grade book: one row per student and exercise, appended as each submission "
                             "finishes; a rerun skips the submissions FILE holds with the same sha256")
    parser.add_argument("--force", action="store_true",
                        help="with --csv: grade again the submissions FILE already holds")
    # the instructor's path (autograder.grading.runner, autograder.grading.reference)
    parser.add_argument("--reference", type=Path, default=None, metavar="DIR",
                        help="grade against the solution notebooks in DIR (e.g. solutions/) instead of the stored "
                             "expected data: the probes' inputs are drawn from a fresh salt the submission cannot "
                             "know, the reference outputs for it are computed from DIR in a process that runs no "
                             "student code, and the student's code runs as an unprivileged user in an empty folder "
                             "that cannot read DIR, the reference outputs or autograder/expected: replayed or forged "
                             "results fail the checks judged against those outputs ('rejected: ...' or "
                             "'failed: ...'). Needs root on Linux or a container where you are root (Gradescope, a "
                             "JupyterHub grader pod) to switch to that user. Outside the guarantee: checks judged by "
                             "thresholds alone (the integration checks), a kernel exploit "
                             "(autograder/grading/reference.py)")
    parser.add_argument("--salt", type=int, default=None, metavar="N",
                        help="with --reference: the probe salt (>= 1) instead of a fresh one, to regrade exactly "
                             "as a report said (the report prints the salt it used)")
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


def parse_timeouts(values: list[str] | None) -> float | dict[str, float] | None:
    """``--timeout`` as ``grade_notebook`` takes it: None (each exercise's own), seconds for every exercise
    (``S``), or ``{id: seconds}`` (``ID=S``; with a plain ``S`` too, every exercise is in it). ``ValueError``
    with the option's problem."""
    from autograder import contract

    if not values:
        return None
    every: float | None = None
    each: dict[str, float] = {}
    known = [ex.id for ex in contract.exercises()]
    for value in values:
        name, sep, text = str(value).rpartition("=")
        try:
            seconds = float(text)
        except ValueError:
            raise ValueError(f"--timeout {value}: give seconds (--timeout 120) or an exercise and its seconds "
                             "(--timeout 04.diffusion_integration=300)") from None
        if not seconds > 0 or seconds == float("inf"):
            raise ValueError(f"--timeout must be > 0 seconds, got {text}")
        if not sep:
            every = seconds
        elif name not in known:
            raise ValueError(f"--timeout {value}: unknown exercise {name}; see course-il grade --list")
        else:
            each[name] = seconds
    if not each:
        return every
    return {**({ex: every for ex in known} if every is not None else {}), **each}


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
    from autograder.grading import StaleExpectedError, format_result, results_file_names, write_gradescope
    from autograder.grading.batch import (GradesCsv, Graded, Progress, csv_rows, expand_paths, grade_each, sha256_of,
                                          student_names)

    if args.list:
        print(contract_table())
        return 0
    if not args.notebooks:
        return _usage("give one or more notebook files, e.g. notebooks/01_behavior_cloning.ipynb "
                      "(or --list for the exercises)")
    try:
        timeout = parse_timeouts(args.timeout)
    except ValueError as exc:
        return _usage(str(exc))
    if args.memory_mb < 0:
        return _usage(f"--memory-mb must be >= 0 (0: no limit), got {args.memory_mb}")
    if args.exercise:
        known = {ex.id for ex in contract.exercises()}
        unknown = [e for e in args.exercise if e not in known]
        if unknown:
            return _usage(f"unknown exercise {', '.join(unknown)}; see course-il grade --list")
    if args.json is not None and args.json_dir is not None:
        return _usage("give --json FILE (one notebook) or --json-dir DIR (one file per notebook), not both")
    if args.jobs is not None and args.jobs < 1:
        return _usage(f"--jobs must be >= 1, got {args.jobs}")
    if args.force and args.csv is None:
        return _usage("--force regrades what the --csv grade book holds: give --csv FILE too")
    paths, unmatched = expand_paths(args.notebooks)
    for pattern in unmatched:
        print(f"course-il grade: no file matches {pattern}", file=sys.stderr)
    if not paths:
        print("course-il grade: no file could be graded", file=sys.stderr)
        return EXIT_NOTHING_GRADED
    if args.json is not None and len(paths) > 1:
        return _usage(f"--json writes the results.json of one submission, but {len(paths)} notebooks were "
                      "given: use --json-dir DIR for one results file per notebook")
    resolved = []
    for path in paths:
        path, note = resolve_notebook(path)
        if note:
            print(note)
        resolved.append(path)
    names: dict[Path, str] = {}
    if args.json_dir is not None:
        try:
            names = results_file_names(resolved)
        except ValueError as exc:
            return _usage(str(exc))
    students = student_names(resolved)
    # grade_notebook's keyword arguments, the same for every file (and every worker)
    options = {"timeout": timeout, "memory_mb": args.memory_mb or None, "exercise_ids": args.exercise}
    if args.salt is not None and args.reference is None:
        return _usage("--salt goes with --reference DIR (the stored expected data are those of the unsalted probes)")
    if args.reference is not None:  # one salt for the whole batch, so each reference output is computed once
        from autograder.grading.reference import share_reference_dir
        from autograder.grading.runner import draw_salt

        if not args.reference.is_dir():
            return _usage(f"--reference {args.reference}: no such folder (give the solutions folder, e.g. solutions/)")
        if args.salt is not None and args.salt < 1:
            return _usage(f"--salt must be >= 1 (0 is the stored cases, which a submission can know), got {args.salt}")
        options.update(reference=args.reference, salt=draw_salt() if args.salt is None else args.salt)
        share_reference_dir()
        print(f"probe salt {options['salt']} (reference outputs from {args.reference}/; regrade exactly with "
              f"--reference {args.reference} --salt {options['salt']})", flush=True)

    todo, book, shas = resolved, None, {}
    if args.csv is not None:
        try:
            book = GradesCsv(args.csv, force=args.force)
        except ValueError as exc:
            return _usage(str(exc))
        shas = {p: sha256_of(p) for p in resolved}
        todo = [p for p in resolved if not book.done(p, shas[p], args.exercise)]
        if len(todo) < len(resolved):
            print(f"course-il grade: {len(resolved) - len(todo)} of {len(resolved)} submissions are in {args.csv} "
                  "already with the same content (sha256): not graded again (--force grades them again)",
                  file=sys.stderr)
        book.start(todo, args.exercise)

    if args.reference is not None:  # the reference outputs once for the batch, before any student code runs
        from autograder.grading.reference import ReferenceUnavailable, reference_outputs
        from autograder.grading.runner import GradingError, ReferenceFailed, identify, isolation_options

        stems = set()
        for path in todo:
            try:
                stems.add(identify(path))
            except GradingError:  # reported with that file's results
                pass
        try:
            isolation_options(args.reference)  # this machine can isolate the student's code
            for stem in sorted(stems):
                reference_outputs(args.reference, stem, options["salt"], {
                    ex.check for ex in contract.exercises(stem) if not args.exercise or ex.id in args.exercise})
        except (ReferenceUnavailable, ReferenceFailed) as exc:
            print(f"course-il grade: the grader cannot grade anything: {exc}", file=sys.stderr)
            return EXIT_NOTHING_GRADED

    progress = Progress(len(todo)) if len(todo) > 1 else None
    done: list[Graded] = []
    batch = grade_each(todo, jobs=args.jobs, **options)
    try:
        for graded in batch:
            result = graded.result
            if progress:
                progress.clear()
            if graded.note:  # said once, on stderr; the results files still record it with 0 points
                print(f"course-il grade: {graded.note}{_missing_hint(graded.path)}", file=sys.stderr)
            else:
                print(format_result(result))
                print(flush=True)
            if book is not None:
                book.append(csv_rows(result, students[graded.path], str(graded.path), shas[graded.path]))
            done.append(graded)  # counted as soon as its rows are in the grade book (what a Ctrl-C reports)
            if args.json_dir is not None:
                write_gradescope(result, args.json_dir / names[graded.path])
            if progress:
                progress.advance(f"{students[graded.path]}: {result.score:g} / {result.max_score:g}")
    except StaleExpectedError as exc:  # the grader's fault, the same for every file: stop, write nothing more
        if progress:
            progress.close()
        print(f"course-il grade: the grader cannot grade anything: {exc}", file=sys.stderr)
        return EXIT_NOTHING_GRADED
    except KeyboardInterrupt:
        batch.close()  # stops the workers and the exercise in flight
        if progress:
            progress.close()
        kept = f"; {args.csv} holds them: run the same command again to grade the rest" if book is not None else ""
        print(f"course-il grade: interrupted after {len(done)} of {len(todo)} notebooks{kept}", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        batch.close()
        if progress:
            progress.close()

    results = [g.result for g in done]
    graded = [r for r in results if r.error is None]
    if len(results) > 1:
        total = sum(r.score for r in results)
        best = sum(r.max_score for r in results)
        failed = len(results) - len(graded)
        print(f"{len(results)} notebooks: {total:g} / {best:g} points"
              + (f"; {failed} could not be graded (0 points)" if failed else ""))
    if args.json is not None and results:
        print(f"wrote {write_gradescope(results[0], args.json)}")
    if args.json_dir is not None:
        print(f"wrote {len(results)} results files to {args.json_dir}")
    if book is not None:
        print(f"wrote the rows of {len(results)} submissions to {args.csv} "
              f"({len(resolved) - len(todo)} were there already)")
    if not graded and len(todo) == len(resolved):
        print("course-il grade: no file could be graded", file=sys.stderr)
        return EXIT_NOTHING_GRADED
    bugs = [(r.path, e) for r in results for e in r.grader_errors]
    broken = [g.path for g in done if g.grader_failed]
    if bugs or broken:
        what = [f"{p.name}: {e.exercise.id}" for p, e in bugs] + [f"{p}" for p in broken]
        print(f"course-il grade: the grader failed while judging {len(bugs)} exercise(s) and grading {len(broken)} "
              f"file(s) ({', '.join(what)}): a bug in the grader, not in the submissions", file=sys.stderr)
        return EXIT_GRADER_ERROR
    return 0
