"""Grade a class: many submissions, in parallel worker processes, into a CSV that a rerun resumes.

``grade_each(paths, jobs=N, **options)`` grades every file with ``grade_notebook``
(``options``: its keyword arguments) and yields a ``Graded`` per file as it
finishes, in the order they finish. With ``jobs`` None the files are graded one
after the other in this process; with ``jobs >= 1`` in that many worker
processes, each grading one notebook at a time (its exercises still run in
their own sandboxed children). Whatever happens to one file — the file cannot be
graded, the grader raises on it, its worker dies (a submission that kills its
parent process, the OOM killer) — becomes a 0-point result with that message,
and the other files are graded. Only stale expected data (``StaleExpectedError``,
the grader's fault and the same for every file) stop the batch.

``GradesCsv`` is the class's grade book: one row per student and exercise
(``CSV_COLUMNS``), appended and flushed as each submission finishes, so that a
batch killed at any moment loses at most the submissions in flight; a rerun
skips the submissions whose rows it already holds for the same file content
(sha256).

``expand_paths`` expands glob patterns itself (a quoted pattern works without a
shell, and on Windows); ``student_names`` names each submission after the part
of its path that differs from the others' (``submissions/alice/01.ipynb`` ->
``alice``).

``grade_files(notebooks, options, ...)`` is the whole of ``course-il grade`` after
its parser: the paths, the grade book, the instructor's reference outputs, the
tables, the results files and the exit status (``EXIT_*``).
"""

from __future__ import annotations

import csv
import glob
import hashlib
import io
import os
import signal
import sys
import time
import traceback
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, TextIO

from autograder.grading.options import GradeOptions
from autograder.grading.runner import GradingError, NotebookResult, StaleExpectedError, grade_notebook, ungradable

# the columns of the grade book; ``exercise`` is empty on the one row of a file that names no assignment;
# ``salt`` is the probe salt of the instructor's path (``--reference``; regrade exactly with ``--salt``), else empty
CSV_COLUMNS = ("student", "path", "notebook", "exercise", "points", "max_points", "status", "summary", "sha256",
               "graded_at", "salt")

# Every worker and every child it starts: one torch thread, and OpenMP threads that sleep instead of
# spinning (two busy-waiting torch processes on 2 cores ran 80x slower than one).
WORKER_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OMP_WAIT_POLICY": "PASSIVE", "MPLBACKEND": "Agg"}


# ------------------------------------------------------------------ which files, which students


def expand_paths(args: Sequence[str | Path]) -> tuple[list[Path], list[str]]:
    """The files to grade, in order and each once, and the patterns that matched nothing.

    A path that exists is taken as it is (even with ``[`` in its name); one with
    ``*``, ``?`` or ``[`` is a glob pattern (``**`` recurses), expanded in sorted
    order; any other path is kept, so that a missing file is reported as one.
    """
    out: list[Path] = []
    seen: set[Path] = set()
    unmatched: list[str] = []

    def add(path: Path) -> None:
        key = path.resolve()
        if key not in seen:
            seen.add(key)
            out.append(path)

    for arg in args:
        text = str(arg)
        if Path(text).exists() or not glob.has_magic(text):
            add(Path(text))
            continue
        matches = sorted(glob.glob(text, recursive=True))
        if not matches:
            unmatched.append(text)
        for match in matches:
            add(Path(match))
    return out, unmatched


def student_names(paths: Sequence[Path]) -> dict[Path, str]:
    """Each submission's student: the first part of its path below the folder all of them share.

    ``submissions/alice/01.ipynb`` and ``submissions/bob/01.ipynb`` give ``alice`` and ``bob``;
    files side by side (``alice.ipynb``, ``bob.ipynb``) give their stems; a lone file its folder's name.
    """
    resolved = [Path(p).resolve() for p in paths]
    if len(resolved) == 1:
        return {paths[0]: resolved[0].parent.name or resolved[0].stem}
    common = Path(os.path.commonpath([str(p.parent) for p in resolved])) if resolved else Path()
    names = {}
    for given, full in zip(paths, resolved):
        rel = full.relative_to(common)
        names[given] = rel.parts[0] if len(rel.parts) > 1 else rel.stem
    return names


def sha256_of(path: Path) -> str:
    """The file's sha256 (hex), or ``""`` when it cannot be read (missing: its rows say so)."""
    digest = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                digest.update(block)
    except OSError:
        return ""
    return digest.hexdigest()


# ------------------------------------------------------------------ the grade book


def csv_rows(result: NotebookResult, student: str, path: str, sha256: str) -> list[dict[str, str]]:
    """The grade-book rows of one submission: one per exercise, or one row (no exercise) for a file
    that names no assignment."""
    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    salt = getattr(result, "salt", None)
    base = {"student": student, "path": path, "notebook": result.notebook, "sha256": sha256, "graded_at": stamp,
            "salt": str(salt) if salt else ""}
    if not result.results:
        summary = f"error: {result.error}" if result.error else "no exercise graded"
        return [{**base, "exercise": "", "points": "0", "max_points": "0", "status": "error", "summary": summary}]
    return [{**base, "exercise": r.exercise.id, "points": f"{r.score:g}", "max_points": f"{r.max_score:g}",
             "status": r.status, "summary": r.summary} for r in result.results]


class GradesCsv:
    """``grades.csv``: read what an earlier run left, then append each submission's rows as it finishes.

    A submission is *done* when the file holds rows with its current sha256 for
    every exercise asked for (or its no-exercise error row). ``start(todo)``
    rewrites the file without the rows that the submissions about to be graded
    will replace (another sha256, or the exercises asked for again), so that
    the file ends with each submission once. A line cut short by a kill is dropped.
    """

    def __init__(self, path: str | Path, force: bool = False) -> None:
        self.path = Path(path)
        self.force = force
        self.rows: list[dict[str, str]] = []
        self._by_path: dict[str, list[dict[str, str]]] = {}
        if self.path.exists():
            with self.path.open(newline="", encoding="utf-8") as f:
                reader = csv.DictReader(f)
                if tuple(reader.fieldnames or ()) != CSV_COLUMNS:
                    raise ValueError(f"{self.path} is not a grade book of course-il grade (its columns are "
                                     f"{', '.join(reader.fieldnames or []) or 'none'}): give another --csv FILE")
                self.rows = [row for row in reader if None not in row.values() and None not in row]
        self._index()

    @staticmethod
    def _key(path: str | Path) -> str:
        return str(Path(path).resolve())

    def _index(self) -> None:
        self._by_path = {}
        for row in self.rows:
            self._by_path.setdefault(self._key(row["path"]), []).append(row)

    def done(self, path: Path, sha256: str, exercise_ids: Sequence[str] | None) -> bool:
        """Does the file already hold this submission, at this content, for these exercises?"""
        from autograder import contract

        if self.force:
            return False
        rows = self._by_path.get(self._key(path), [])
        if not rows or any(r["sha256"] != sha256 for r in rows):
            return False
        have = {r["exercise"] for r in rows}
        if "" in have:
            return True
        if exercise_ids is None:
            notebook = rows[0]["notebook"]
            want = {ex.id for ex in contract.exercises(notebook)} if notebook in contract.NOTEBOOKS else {"?"}
        else:
            want = set(exercise_ids)
        return want <= have

    def start(self, todo: Sequence[Path], exercise_ids: Sequence[str] | None) -> None:
        """Drop the rows the submissions in ``todo`` will replace, and write the file (atomically)."""
        keys = {self._key(p) for p in todo}
        ids = None if exercise_ids is None else set(exercise_ids) | {""}
        self.rows = [r for r in self.rows
                     if self._key(r["path"]) not in keys or (ids is not None and r["exercise"] not in ids)]
        self._index()
        tmp = self.path.with_name(self.path.name + ".tmp")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with tmp.open("w", newline="", encoding="utf-8") as f:
            writer = csv.DictWriter(f, CSV_COLUMNS)
            writer.writeheader()
            writer.writerows(self.rows)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)

    def append(self, rows: list[dict[str, str]]) -> None:
        """Append one submission's rows in one write, flushed to disk: a kill loses none of them or,
        at worst, cuts the last line (dropped when read back)."""
        buf = io.StringIO()
        csv.DictWriter(buf, CSV_COLUMNS).writerows(rows)
        with self.path.open("a", newline="", encoding="utf-8") as f:
            f.write(buf.getvalue())
            f.flush()
            os.fsync(f.fileno())
        self.rows += rows
        for row in rows:
            self._by_path.setdefault(self._key(row["path"]), []).append(row)


# ------------------------------------------------------------------ grading one file, in a worker or here


@dataclass
class Graded:
    """One file's outcome: its result (0 points with the error when it could not be graded), a note
    for stderr (why it could not be graded), and whether the grader itself failed on it."""

    path: Path
    result: NotebookResult
    note: str | None = None
    grader_failed: bool = False


def grade_one(path: Path, options: dict[str, Any]) -> Graded:
    """``grade_notebook(path, **options)``, with every failure but stale expected data made a result."""
    try:
        return Graded(path, grade_notebook(path, **options))
    except StaleExpectedError:
        raise
    except GradingError as exc:
        return Graded(path, ungradable(path, str(exc), options.get("exercise_ids")), note=f"{path}: {exc}")
    except Exception as exc:  # a bug in the grader, on this one file: reported, the batch goes on
        tb = "".join(traceback.format_exception(exc)).rstrip()
        message = f"the grader failed on this file ({type(exc).__name__}: {exc}); tell your instructor\n{tb}"
        return Graded(path, ungradable(path, message, options.get("exercise_ids")),
                      note=f"{path}: the grader failed: {type(exc).__name__}: {exc}", grader_failed=True)


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def _worker_main(conn, options: dict[str, Any], batch_pid: int | None = None) -> None:
    """A worker: grade the files the batch sends, one at a time, until it sends None or goes away.

    SIGTERM (from the batch on Ctrl-C, or when the batch dies) raises KeyboardInterrupt, so the
    sandbox's cleanup kills the exercise child in flight before the worker exits. SIGINT is the
    batch's to handle (a Ctrl-C in the terminal reaches the whole process group). ``batch_pid``: the
    batch's pid (a worker whose parent is another process now was orphaned before it could ask for
    SIGTERM on the batch's death; pid 1 is no sign of that: the batch is pid 1 in a container).
    """
    from autograder.grading import sandbox
    from autograder.grading.supervisor import die_with_parent

    sandbox._said_portable = True  # the batch says it once for all its workers
    os.environ.update(WORKER_ENV)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _raise_interrupt)
    die_with_parent(signal.SIGTERM)  # the batch dies (even by SIGKILL): nothing grades on
    if batch_pid is not None and os.getppid() != batch_pid:  # the batch died before the line above
        return
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)
    try:
        while True:
            task = conn.recv()
            if task is None:
                return
            index, path = task
            try:
                graded = grade_one(Path(path), options)
                conn.send(("graded", index, graded))
            except StaleExpectedError as exc:
                conn.send(("stale", index, str(exc)))
    except (KeyboardInterrupt, EOFError, BrokenPipeError):
        return
    finally:
        # exiting (the zygote's shutdown waits for it): the batch's second SIGTERM, after its grace, ends the
        # worker quietly instead of a KeyboardInterrupt traceback from an exit hook on the batch's stderr
        signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _worker_process(conn, options: dict[str, Any], batch_pid: int | None = None) -> None:
    """A worker process: ``_worker_main``, then its zygote stopped and the process ended at once (``os._exit``).

    The interpreter's own teardown, with torch loaded, costs a worker about 0.6 CPU seconds, which a Ctrl-C on
    a loaded machine would wait for; the worker holds nothing that needs it (its exercises' folders are gone,
    its results went over the pipe), and the zygote's exit hook is called here.
    """
    code = 0
    try:
        _worker_main(conn, options, batch_pid)
    except KeyboardInterrupt:  # a SIGTERM before the worker's loop: nothing to say
        pass
    except BaseException:
        traceback.print_exc()
        code = 1
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a second SIGTERM while the zygote stops: quietly
        zygote = sys.modules.get("autograder.grading.zygote")
        try:
            if zygote is not None:
                zygote.shutdown()
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)


class _Worker:
    def __init__(self, ctx, options: dict[str, Any]) -> None:
        self.conn, theirs = ctx.Pipe()
        self.process = ctx.Process(target=_worker_process, args=(theirs, options, os.getpid()), daemon=True,
                                   name="course-il-grade-worker")
        saved = {k: os.environ.get(k) for k in WORKER_ENV}
        os.environ.update(WORKER_ENV)  # the spawned interpreter starts with them, before any import
        try:
            self.process.start()
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        theirs.close()
        self.task: tuple[int, Path] | None = None

    def send(self, index: int, path: Path) -> None:
        self.task = (index, path)
        self.conn.send((index, str(path)))

    def ask_to_stop(self) -> None:
        """Ask it to exit: None when it is idle, SIGTERM when it is busy (or the pipe is gone)."""
        if not self.process.is_alive():
            return
        try:
            if self.task is None:
                self.conn.send(None)
                return
        except (OSError, ValueError):
            pass
        self.process.terminate()


def _stop_all(workers: Sequence[_Worker], grace: float) -> None:
    """Stop every worker at once: each is asked (``ask_to_stop``), then those still running after ``grace``
    seconds get SIGTERM, and SIGKILL after ``grace`` more. The workers wind down side by side (each kills its
    exercise in flight and stops its zygote), so a Ctrl-C costs the slowest of them, not their sum."""
    for w in workers:
        w.ask_to_stop()
    for sig in (signal.SIGTERM, signal.SIGKILL):
        deadline = time.monotonic() + grace
        for w in workers:
            w.process.join(max(0.0, deadline - time.monotonic()))
        late = [w for w in workers if w.process.is_alive()]
        if not late:
            break
        for w in late:
            if sig == signal.SIGKILL:
                w.process.kill()
            else:
                w.process.terminate()
    for w in workers:
        w.process.join()  # SIGKILL: a matter of milliseconds
        w.conn.close()


def _in_workers(paths: Sequence[Path], jobs: int, options: dict[str, Any]) -> Iterator[Graded]:
    import multiprocessing
    from multiprocessing.connection import wait

    from autograder.grading.sandbox import exit_description, say_portable

    say_portable()
    # spawn, not fork: a fresh interpreter on every platform, and nothing of this process's state copied
    ctx = multiprocessing.get_context("spawn")
    todo = deque(enumerate(paths))
    workers: list[_Worker] = []
    try:
        workers = [_Worker(ctx, options) for _ in range(min(jobs, len(paths)))]
        while True:
            for i, w in enumerate(workers):
                if w.task is None and todo:
                    if not w.process.is_alive():  # died while idle (the OOM killer): a new one
                        _stop_all([w], 1.0)
                        workers[i] = w = _Worker(ctx, options)
                    task = todo.popleft()
                    try:
                        w.send(*task)
                    except OSError:  # it died just now: the file goes back to the queue, to a new worker
                        w.task = None
                        _stop_all([w], 1.0)
                        workers[i] = _Worker(ctx, options)
                        todo.appendleft(task)
            busy = [w for w in workers if w.task is not None]
            if not busy:
                return
            ready = set(wait([w.conn for w in busy] + [w.process.sentinel for w in busy]))
            for w in busy:
                if w.conn not in ready and w.process.sentinel not in ready:
                    continue
                index, path = w.task
                message = None
                try:
                    if w.conn.poll():
                        message = w.conn.recv()
                except (EOFError, OSError):
                    message = None
                if message is None:  # the worker died with this file in hand
                    w.process.join(5)
                    why = exit_description(w.process.exitcode)
                    error = (f"the process grading this file died ({why}) before it finished: does the "
                             "submission kill its parent process, or use far more memory than the limit?")
                    w.task = None
                    _stop_all([w], 1.0)
                    workers[workers.index(w)] = _Worker(ctx, options)
                    yield Graded(path, ungradable(path, error, options.get("exercise_ids")),
                                 note=f"{path}: {error}")
                    continue
                w.task = None
                kind, _, payload = message
                if kind == "stale":
                    raise StaleExpectedError(payload)
                yield payload
    finally:
        _stop_all(workers, grace=5.0)


def grade_each(paths: Sequence[Path], jobs: int | None = None, **options: Any) -> Iterator[Graded]:
    """Grade each file with ``grade_notebook(path, **options)``; yield a ``Graded`` per file as it finishes.

    ``jobs`` None: one after the other in this process; ``jobs >= 1``: that many worker processes.
    Raises ``StaleExpectedError`` (after stopping the workers) when the grader's expected data are
    stale. Closing the generator (Ctrl-C in the loop over it) stops the workers and the exercise
    children they run.
    """
    if jobs is None:
        for path in paths:
            yield grade_one(path, options)
        return
    if jobs < 1:
        raise ValueError(f"jobs must be >= 1, got {jobs}")
    previous = signal.getsignal(signal.SIGTERM)
    # a SIGTERM to the batch stops it as Ctrl-C does: workers and their children included
    handler_set = False
    try:
        signal.signal(signal.SIGTERM, _raise_interrupt)
        handler_set = True
    except ValueError:  # not the main thread
        pass
    try:
        yield from _in_workers(paths, jobs, options)
    finally:
        if handler_set:
            signal.signal(signal.SIGTERM, previous)


# ------------------------------------------------------------------ the progress bar


class Progress:
    """done/total, submissions per minute and the time left, on stderr.

    On a terminal one line redrawn in place (``clear()`` before printing
    anything else); elsewhere (a log, CI) one line per finished submission.
    """

    def __init__(self, total: int, stream: TextIO | None = None, width: int = 24) -> None:
        self.total, self.done, self.width = total, 0, width
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.monotonic()
        self._shown = False
        self.draw()  # 0/total at once on a terminal: the batch has started

    def _line(self) -> str:
        elapsed = time.monotonic() - self.t0
        rate = 60.0 * self.done / elapsed if elapsed > 0 and self.done else 0.0
        left = self.total - self.done
        eta = _clock(left * 60.0 / rate) if rate else "?"
        filled = int(self.width * self.done / self.total) if self.total else self.width
        bar = "#" * filled + "-" * (self.width - filled)
        return (f"grading [{bar}] {self.done}/{self.total}  {rate:.1f}/min  "
                f"elapsed {_clock(elapsed)}  ETA {eta if left else '0:00'}")

    def advance(self, what: str = "") -> None:
        self.done += 1
        if self.tty:
            self.draw()
        else:
            print(self._line() + (f"  ({what})" if what else ""), file=self.stream, flush=True)

    def draw(self) -> None:
        if self.tty:
            self.stream.write("\r" + self._line() + "\033[K")
            self.stream.flush()
            self._shown = True

    def clear(self) -> None:
        """Erase the bar (it is drawn again at the next ``advance``)."""
        self._leave("\r\033[K")

    def close(self) -> None:
        """End the bar's line."""
        self._leave("\n")

    def _leave(self, text: str) -> None:
        if self.tty and self._shown:
            self.stream.write(text)
            self.stream.flush()
            self._shown = False


def _clock(seconds: float) -> str:
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


# ------------------------------------------------------------------ course-il grade, after its parser

EXIT_NOTHING_GRADED = 2
EXIT_GRADER_ERROR = 3
EXIT_INTERRUPTED = 130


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


def usage(message: str) -> int:
    """Say what is wrong with the command line of ``course-il grade``; its exit status."""
    print(f"course-il grade: {message}", file=sys.stderr)
    return EXIT_NOTHING_GRADED


def grade_files(notebooks: Sequence[Path], options: GradeOptions, *, json_path: Path | None = None,
                json_dir: Path | None = None, csv_path: Path | None = None, force: bool = False) -> int:
    """Grade ``notebooks`` (paths or glob patterns) with ``options``; print each table as it finishes and the
    summary; write the Gradescope results (``json_path`` for one notebook, ``json_dir`` one file per notebook) and
    the grade book (``csv_path``, resumed unless ``force``). The exit status of ``course-il grade``."""
    from autograder import contract
    from autograder.grading.report import format_result, results_file_names, write_gradescope

    if json_path is not None and json_dir is not None:
        return usage("give --json FILE (one notebook) or --json-dir DIR (one file per notebook), not both")
    if force and csv_path is None:
        return usage("--force regrades what the --csv grade book holds: give --csv FILE too")
    paths, unmatched = expand_paths(notebooks)
    for pattern in unmatched:
        print(f"course-il grade: no file matches {pattern}", file=sys.stderr)
    if not paths:
        print("course-il grade: no file could be graded", file=sys.stderr)
        return EXIT_NOTHING_GRADED
    if json_path is not None and len(paths) > 1:
        return usage(f"--json writes the results.json of one submission, but {len(paths)} notebooks were "
                      "given: use --json-dir DIR for one results file per notebook")
    resolved = []
    for path in paths:
        path, note = resolve_notebook(path)
        if note:
            print(note)
        resolved.append(path)
    names: dict[Path, str] = {}
    if json_dir is not None:
        try:
            names = results_file_names(resolved)
        except ValueError as exc:
            return usage(str(exc))
    students = student_names(resolved)
    try:
        options.check_reference()
    except ValueError as exc:
        return usage(str(exc))
    salt = None
    if options.reference is not None:  # one salt for the whole batch, so each reference output is computed once
        from autograder.grading.reference import share_reference_dir
        from autograder.grading.runner import draw_salt

        salt = draw_salt() if options.salt is None else options.salt
        share_reference_dir()
        print(f"probe salt {salt} (reference outputs from {options.reference}/; regrade exactly with "
              f"--reference {options.reference} --salt {salt})", flush=True)
    kwargs = options.grade_kwargs(salt=salt)

    todo, book, shas = resolved, None, {}
    if csv_path is not None:
        try:
            book = GradesCsv(csv_path, force=force)
        except ValueError as exc:
            return usage(str(exc))
        shas = {p: sha256_of(p) for p in resolved}
        todo = [p for p in resolved if not book.done(p, shas[p], kwargs["exercise_ids"])]
        if len(todo) < len(resolved):
            print(f"course-il grade: {len(resolved) - len(todo)} of {len(resolved)} submissions are in {csv_path} "
                  "already with the same content (sha256): not graded again (--force grades them again)",
                  file=sys.stderr)
        book.start(todo, kwargs["exercise_ids"])

    if options.reference is not None:  # the reference outputs once for the batch, before any student code runs
        from autograder.grading.reference import ReferenceUnavailable, reference_outputs
        from autograder.grading.runner import ReferenceFailed, identify, isolation_options

        stems = set()
        for path in todo:
            try:
                stems.add(identify(path))
            except GradingError:  # reported with that file's results
                pass
        try:
            isolation_options(options.reference)  # this machine can isolate the student's code
            for stem in sorted(stems):
                reference_outputs(options.reference, stem, salt, {
                    ex.check for ex in contract.exercises(stem)
                    if not options.exercise_ids or ex.id in options.exercise_ids})
        except (ReferenceUnavailable, ReferenceFailed) as exc:
            print(f"course-il grade: the grader cannot grade anything: {exc}", file=sys.stderr)
            return EXIT_NOTHING_GRADED

    progress = Progress(len(todo)) if len(todo) > 1 else None
    done: list[Graded] = []
    batch = grade_each(todo, jobs=options.jobs, **kwargs)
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
            if json_dir is not None:
                write_gradescope(result, json_dir / names[graded.path])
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
        kept = f"; {csv_path} holds them: run the same command again to grade the rest" if book is not None else ""
        print(f"course-il grade: interrupted after {len(done)} of {len(todo)} notebooks{kept}", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        batch.close()
        if progress:
            progress.close()

    results = [g.result for g in done]
    graded_ok = [r for r in results if r.error is None]
    if len(results) > 1:
        total = sum(r.score for r in results)
        best = sum(r.max_score for r in results)
        failed = len(results) - len(graded_ok)
        print(f"{len(results)} notebooks: {total:g} / {best:g} points"
              + (f"; {failed} could not be graded (0 points)" if failed else ""))
    if json_path is not None and results:
        print(f"wrote {write_gradescope(results[0], json_path)}")
    if json_dir is not None:
        print(f"wrote {len(results)} results files to {json_dir}")
    if book is not None:
        print(f"wrote the rows of {len(results)} submissions to {csv_path} "
              f"({len(resolved) - len(todo)} were there already)")
    if not graded_ok and len(todo) == len(resolved):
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
