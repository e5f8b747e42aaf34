"""Batch grading: ``course-il grade 'submissions/*/NN.ipynb' --jobs N --csv grades.csv``.

One cheap exercise (``01.mse_bc_loss``, a few ms of probes) keeps each grading at
about one child start-up; the batches run in worker processes, through the
console script where a test kills or interrupts them.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from autograder.cli import main as course_il_main
from autograder.grading.batch import CSV_COLUMNS, GradesCsv, Progress, expand_paths, student_names
from wrong.build import RELEASE_01, SOLUTION_01, replace_cells

EXERCISE = "01.mse_bc_loss"
NB = "01_behavior_cloning.ipynb"
SIG = "def mse_bc_loss(policy, obs, act):\n"
linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")

def waiting_loss(marker: Path, go: Path) -> str:
    """A correct ``mse_bc_loss`` that holds ``marker`` open (how the test finds the process that runs it, whatever
    PID namespace that process is in), then waits until ``go`` exists."""
    return "import os, time\n_held = []\n" + SIG + f"""\
    _held.append(open({str(marker)!r}, "a"))
    while not os.path.exists({str(go)!r}):
        time.sleep(0.1)
    return ((policy(obs) - act) ** 2).sum(-1).mean()
"""


def holders(path: Path) -> list[int]:
    """The processes (this machine's pids) that hold ``path`` open."""
    found = []
    for fd_dir in Path("/proc").glob("[0-9]*/fd"):
        try:
            if any(os.readlink(fd) == str(path) for fd in fd_dir.iterdir()):
                found.append(int(fd_dir.parent.name))
        except OSError:
            continue
    return found


def ignores_sigint(pid: int) -> bool:
    """Does process ``pid`` ignore SIGINT (its ``SigIgn`` mask in ``/proc``)?"""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("SigIgn:"):
            return bool(int(line.split()[1], 16) >> (signal.SIGINT - 1) & 1)
    return False


def worker_above(pid: int) -> int | None:
    """The batch's worker process above ``pid``: its topmost ancestor that multiprocessing spawned."""
    worker = None
    while pid > 1:
        try:
            pid = int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
            if b"--multiprocessing-fork" in Path(f"/proc/{pid}/cmdline").read_bytes():
                worker = pid
        except (OSError, ValueError, IndexError):
            break
    return worker


def run_grade(argv: list[str]) -> int:
    """``course-il grade ARGV``, in this process; its exit status."""
    return course_il_main(["grade", *argv])


def read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def submissions(root: Path, solved: list[str], stubs: list[str]) -> Path:
    for name in solved:
        (root / name).mkdir(parents=True)
        (root / name / NB).write_bytes(SOLUTION_01.read_bytes())
    for name in stubs:
        (root / name).mkdir(parents=True)
        (root / name / NB).write_bytes(RELEASE_01.read_bytes())
    return root


def graded_students(stderr: str) -> list[str]:
    """The students of the progress lines ``grading [...] 3/6 ... (alice: 3 / 3)`` (stderr is not a terminal)."""
    return [line.rsplit("(", 1)[1].split(":")[0] for line in stderr.splitlines()
            if line.startswith("grading [") and line.endswith(")")]


def wait_for(condition, seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.1)
    return condition()


# Starts the batch as a terminal starts a foreground job: SIGINT at its default action, whatever this process
# inherited. A test run started in the background of a script (`bash .ci/run &`, nohup, some CI runners) ignores
# SIGINT, an ignored signal stays ignored across exec, and Python then installs no KeyboardInterrupt handler: the
# batch would rightly ignore the test's Ctrl-C and grade on.
AS_FOREGROUND_JOB = ("import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); "
                     "os.execv(sys.executable, [sys.executable, *sys.argv[1:]])")


def grade_process(pattern: Path, csv_path: Path, *extra: str, cwd: Path, jobs: int = 2,
                  stderr=subprocess.PIPE) -> subprocess.Popen:
    cmd = [sys.executable, "-c", AS_FOREGROUND_JOB, "-m", "autograder.cli", "grade", str(pattern),
           "--jobs", str(jobs), "--csv", str(csv_path), "--exercise", EXERCISE,
           "--timeout", "600", *extra]  # a held exercise must not time out on a slow machine
    return subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=stderr, text=True,
                            start_new_session=True)  # its own process group, as a terminal's job


# ------------------------------------------------------------------ the pieces, without grading


def test_patterns_are_expanded_here_and_paths_kept(tmp_path: Path, monkeypatch) -> None:
    for name in ("bob", "alice", "odd [1]"):
        (tmp_path / "subs" / name).mkdir(parents=True)
        (tmp_path / "subs" / name / NB).write_text("{}")
    monkeypatch.chdir(tmp_path)
    paths, unmatched = expand_paths(["subs/*/01_*.ipynb", "subs/alice/" + NB, "subs/odd [1]/" + NB,
                                     "nope/*.ipynb", "missing.ipynb"])
    assert [p.as_posix() for p in paths] == ["subs/alice/" + NB, "subs/bob/" + NB, "subs/odd [1]/" + NB,
                                             "missing.ipynb"]  # sorted, each once, a literal path kept as it is
    assert unmatched == ["nope/*.ipynb"]
    assert list(student_names(paths[:3]).values()) == ["alice", "bob", "odd [1]"]
    assert list(student_names([Path("s/alice.ipynb"), Path("s/bob.ipynb")]).values()) == ["alice", "bob"]
    assert list(student_names([Path("s/a/x/01.ipynb"), Path("s/b/01.ipynb")]).values()) == ["a", "b"]
    assert list(student_names([Path("subs/alice/01.ipynb")]).values()) == ["alice"]


def _row(path: str, exercise: str, sha: str = "s1", notebook: str = "01_behavior_cloning") -> dict[str, str]:
    return {"student": Path(path).parent.name, "path": path, "notebook": notebook, "exercise": exercise,
            "points": "0", "max_points": "3", "status": "failed", "summary": "failed: x", "sha256": sha,
            "graded_at": "2026-01-01T00:00:00Z", "salt": ""}


def test_grade_book_resume_rules(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    book_path = tmp_path / "grades.csv"
    book = GradesCsv(book_path)
    book.start([], None)
    book.append([_row("a/01.ipynb", EXERCISE), _row("a/01.ipynb", "01.fit")])
    book.append([_row("b/01.ipynb", "", notebook="")])  # a file that names no assignment: one row
    with book_path.open("a") as f:
        f.write("c,c/01.ipynb,01_behavior_cloning,01.fit,4")  # a line cut short by a kill
    book = GradesCsv(book_path)
    assert [r["path"] for r in book.rows] == ["a/01.ipynb", "a/01.ipynb", "b/01.ipynb"]
    a, b, c = Path("a/01.ipynb"), Path("b/01.ipynb"), Path("c/01.ipynb")
    assert book.done(a, "s1", [EXERCISE]) and book.done(a, "s1", [EXERCISE, "01.fit"])
    assert not book.done(a, "s1", None)  # 01.bc_integration was never graded
    assert not book.done(a, "s2", [EXERCISE])  # resubmitted: another content
    assert book.done(b, "s1", None) and not book.done(c, "", None)
    assert not GradesCsv(book_path, force=True).done(a, "s1", [EXERCISE])
    book.start([a], ["01.fit"])  # regrading a's 01.fit drops only that row
    assert [(r["path"], r["exercise"]) for r in read_csv(book_path)] == [("a/01.ipynb", EXERCISE), ("b/01.ipynb", "")]
    book.start([a, b], None)
    assert read_csv(book_path) == []
    (tmp_path / "other.csv").write_text("name,score\nx,1\n")
    with pytest.raises(ValueError, match="is not a grade book of course-il grade"):
        GradesCsv(tmp_path / "other.csv")


def test_progress_line_says_done_total_rate_and_eta(capsys, monkeypatch) -> None:
    from types import SimpleNamespace

    from autograder.grading import batch

    clock = [1000.0]  # the progress bar's clock, not the machine's: a pause of this test changes nothing
    monkeypatch.setattr(batch, "time", SimpleNamespace(monotonic=lambda: clock[0]))
    progress = Progress(4, stream=sys.stderr)
    clock[0] += 30  # two done in 30 s: 4 per minute, 2 left: 30 s
    progress.advance()
    progress.advance("bob: 3 / 3")
    line = capsys.readouterr().err.splitlines()[-1]
    assert line.startswith("grading [############------------] 2/4  4.0/min") and "ETA 0:30" in line
    assert line.endswith("(bob: 3 / 3)")


def test_force_needs_a_grade_book_and_jobs_a_count(capsys) -> None:
    assert run_grade([str(RELEASE_01), "--force"]) == 2
    assert run_grade([str(RELEASE_01), "--jobs", "0"]) == 2
    err = capsys.readouterr().err
    assert "give --csv FILE too" in err and "--jobs must be >= 1" in err


def test_a_pattern_that_matches_nothing_says_so(tmp_path: Path, capsys) -> None:
    assert run_grade([str(tmp_path / "*" / NB)]) == 2
    err = capsys.readouterr().err
    assert f"no file matches {tmp_path / '*' / NB}" in err and "no file could be graded" in err


def test_a_worker_stopped_again_while_it_exits_says_nothing(tmp_path: Path) -> None:
    """The batch stops a worker that outlives its grace with a second SIGTERM; by then the worker is in its exit
    hooks (the zygote's shutdown waits for the zygote): no traceback on the batch's stderr."""
    code = ("import atexit, os, time\n"
            "from multiprocessing import Pipe\n"
            "from autograder.grading import batch\n"
            "atexit.register(time.sleep, 60)  # an exit hook that waits, as the zygote's shutdown does\n"
            "ours, theirs = Pipe()\n"
            "ours.send(None)\n"
            "batch._worker_main(theirs, {}, os.getppid())\n"
            "print('exiting', flush=True)\n")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline() == "exiting\n"
        proc.terminate()
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGTERM and "Traceback" not in err, (proc.returncode, err)


# ------------------------------------------------------------------ batches


@pytest.mark.requires_solutions
@pytest.mark.slow
@linux_only
def test_a_batch_in_two_workers_gives_one_row_per_student_and_exercise(tmp_path: Path, capsys) -> None:
    subs = submissions(tmp_path / "submissions", ["alice", "carol"], ["dave", "erin"])
    marker, go = tmp_path / "bert.running", tmp_path / "go"
    replace_cells(SOLUTION_01, subs / "bert" / NB, {"mse_bc_loss": waiting_loss(marker, go)})
    (subs / "frank").mkdir()
    (subs / "frank" / NB).write_text("print('not a notebook')")
    book, out_dir = tmp_path / "grades.csv", tmp_path / "results"
    killed: list[int] = []

    def kill_berts_worker() -> None:  # what the OOM killer or a crash of the grader would do, mid-grading
        if wait_for(lambda: holders(marker), 180):
            worker = worker_above(holders(marker)[0])
            if worker:
                os.kill(worker, signal.SIGKILL)
                killed.append(worker)
        go.touch()

    killer = threading.Thread(target=kill_berts_worker, daemon=True)
    killer.start()
    pattern = str(subs / "*" / "01_*.ipynb")
    assert run_grade([pattern, "--jobs", "2", "--csv", str(book), "--exercise", EXERCISE,
                      "--json-dir", str(out_dir)]) == 0
    killer.join(10)
    out, err = capsys.readouterr()
    assert killed, "the worker grading bert was not found"
    assert wait_for(lambda: not holders(marker), 30)  # its exercise died with it
    rows = read_csv(book)
    assert list(rows[0]) == list(CSV_COLUMNS)
    by_student = {r["student"]: r for r in rows}
    assert len(rows) == 6 and set(by_student) == {"alice", "bert", "carol", "dave", "erin", "frank"}
    assert all(r["exercise"] == EXERCISE and r["max_points"] == "3" for r in rows)
    assert {s: (r["points"], r["status"]) for s, r in by_student.items()} == {
        "alice": ("3", "passed"), "carol": ("3", "passed"), "dave": ("0", "error"), "erin": ("0", "error"),
        "bert": ("0", "error"), "frank": ("0", "error")}
    assert "not implemented yet" in by_student["dave"]["summary"]
    assert "the process grading this file died (signal SIGKILL)" in by_student["bert"]["summary"]
    assert "not a notebook" in by_student["frank"]["summary"]
    assert by_student["alice"]["sha256"] == by_student["carol"]["sha256"] != by_student["dave"]["sha256"]
    assert by_student["alice"]["path"] == str(subs / "alice" / NB) and by_student["alice"]["notebook"] == NB[:-6]
    # the terminal table and the Gradescope files, as without --jobs
    assert out.count("total") == 4 and "6 notebooks: 6 / 18 points; 2 could not be graded (0 points)" in out
    assert {p.name: json.loads(p.read_text())["score"] for p in out_dir.iterdir()} == {
        f"{s}__01_behavior_cloning.json": 3.0 if s in ("alice", "carol") else 0.0 for s in by_student}
    assert sorted(graded_students(err)) == sorted(by_student) and "6/6" in err


@pytest.mark.requires_solutions
@pytest.mark.slow
@linux_only
def test_a_killed_batch_resumes_without_regrading_and_force_regrades(tmp_path: Path) -> None:
    subs = submissions(tmp_path / "submissions", ["bob", "carol", "dave"], ["erin", "fay"])
    marker, go = tmp_path / "aaron.running", tmp_path / "go"
    replace_cells(SOLUTION_01, subs / "aaron" / NB, {"mse_bc_loss": waiting_loss(marker, go)})  # waits for `go`
    book = tmp_path / "grades.csv"
    pattern = subs / "*" / NB
    proc = grade_process(pattern, book, cwd=tmp_path)
    try:
        # aaron holds one worker (once its exercise runs); once the other has written three submissions as
        # well, kill the batch outright. Either may come first: a loaded machine can start aaron's child late.
        assert wait_for(lambda: book.exists() and len(read_csv(book)) >= 3, 180), "fewer than 3 rows in 180 s"
        assert wait_for(lambda: holders(marker), 180), (
            f"aaron's exercise never ran; rows so far: {[r['student'] for r in read_csv(book)]}")
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    first = read_csv(book)
    kept = [r["student"] for r in first]
    assert 3 <= len(kept) < 6 and "aaron" not in kept and len(set(kept)) == len(kept)
    # nothing grades on: the workers stop with the batch, and the exercise child with its worker
    assert wait_for(lambda: not holders(marker), 30), f"processes {holders(marker)} outlived the batch"

    go.touch()
    again = grade_process(pattern, book, cwd=tmp_path, jobs=1)  # one worker: its start-up is most of the time
    out, err = again.communicate(timeout=300)
    assert again.returncode == 0, err
    assert f"{len(kept)} of 6 submissions are in {book} already" in err
    left = sorted({"aaron", "bob", "carol", "dave", "erin", "fay"} - set(kept))
    # the progress bar (and its per-submission lines) shows only for two or more; the other worker may have
    # finished all five others before the kill, leaving aaron alone
    assert sorted(graded_students(err)) == (left if len(left) > 1 else []), err
    rows = read_csv(book)
    assert rows[: len(first)] == first  # the finished ones untouched (their graded_at too)
    assert sorted(r["student"] for r in rows) == ["aaron", "bob", "carol", "dave", "erin", "fay"]
    assert {r["student"]: r["points"] for r in rows} == {"aaron": "3", "bob": "3", "carol": "3", "dave": "3",
                                                        "erin": "0", "fay": "0"}

    forced = grade_process(pattern, book, "--force", cwd=tmp_path, jobs=1)
    out, err = forced.communicate(timeout=300)
    assert forced.returncode == 0, err
    assert len(graded_students(err)) == 6 and "already" not in err
    rows = read_csv(book)
    assert sorted(r["student"] for r in rows) == ["aaron", "bob", "carol", "dave", "erin", "fay"]  # each once


@pytest.mark.requires_solutions
@pytest.mark.slow
@linux_only
def test_ctrl_c_stops_the_workers_and_the_exercise_in_flight(tmp_path: Path) -> None:
    subs = submissions(tmp_path / "submissions", [], ["bob"])
    marker, go = tmp_path / "aaron.running", tmp_path / "go"
    replace_cells(SOLUTION_01, subs / "aaron" / NB, {"mse_bc_loss": waiting_loss(marker, go)})
    book, log = tmp_path / "grades.csv", tmp_path / "stderr.txt"
    with log.open("w") as stderr:
        proc = grade_process(subs / "*" / NB, book, cwd=tmp_path, stderr=stderr)
    try:
        # bob's progress line, not only his row: the batch counts him done just after it writes the row
        assert wait_for(lambda: holders(marker) and graded_students(log.read_text()) == ["bob"], 180)
        assert not ignores_sigint(proc.pid), "the batch ignores SIGINT, as a background job does: no Ctrl-C reaches it"
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does: the whole foreground group
        proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            proc.kill()
    err = log.read_text()
    assert proc.returncode == 130, err
    assert "interrupted after 1 of 2 notebooks" in err and "run the same command again" in err
    assert "Traceback" not in err
    assert wait_for(lambda: not holders(marker), 30), f"processes {holders(marker)} outlived the batch"
    assert [r["student"] for r in read_csv(book)] == ["bob"]


@pytest.mark.skipif(not sys.platform.startswith("linux") or os.geteuid() != 0 or not shutil.which("unshare"),
                    reason="needs root on Linux and unshare(1) for a PID namespace")
def test_a_batch_that_is_pid_1_of_its_container_still_grades(tmp_path: Path) -> None:
    """``docker run IMAGE course-il grade ... --jobs N`` makes the batch pid 1: its workers' parent is pid 1
    from the start, which is no sign that the batch died."""
    subs = submissions(tmp_path / "submissions", [], ["bob"])
    book = tmp_path / "grades.csv"
    cmd = ["unshare", "--pid", "--fork", "--mount-proc", sys.executable, "-m", "autograder.cli", "grade",
           str(subs / "*" / NB), "--jobs", "1", "--csv", str(book), "--exercise", EXERCISE]
    proc = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    if proc.returncode != 0 and proc.stderr.startswith("unshare:"):  # unshare(1) itself failed, not the batch
        pytest.skip(f"no PID namespace here: {proc.stderr.strip()}")
    rows = read_csv(book)
    assert [(r["student"], r["status"]) for r in rows] == [("bob", "error")], (rows, proc.stderr[-2000:])
    assert rows[0]["summary"].startswith("not done: "), rows[0]["summary"]
