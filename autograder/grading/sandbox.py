"""Run one exercise's probes on a student's notebook in a child process.

The child is a fresh interpreter (``python -m autograder.grading.child``) with
one torch thread, a memory limit (``RLIMIT_AS``), no stdin, its own process
group and a wall-clock timeout, so an exception, an infinite loop, a crash
(segfault, ``os._exit``, ``sys.exit``) or a memory blow-up in student code costs
that exercise only. The child loads the notebook with ``course_il.exercises.load``,
runs the probes and writes their plain data as JSON to a file; judging happens
in the parent, which never runs student code.

This isolates *mistakes*; it is not a security boundary against a student who
sets out to cheat (the child could write any data it likes).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import autograder.core
import course_il
from autograder.grading import DEFAULT_MEMORY_MB, DEFAULT_TIMEOUT

_TAIL = 3000  # characters of the child's stdout/stderr kept for a crash report


@dataclass
class ProbeRun:
    """What came back from one child process.

    ``status``: ``"ok"`` (see ``cases``), ``"load_error"``, ``"timeout"`` or
    ``"crashed"``. ``cases`` maps each case that ran to ``{"status": "ok", "data": ...}``
    or ``{"status": "error", "exception", "message", "memory", "hint", "student_line",
    "student_cell", "traceback"}`` (see ``autograder.grading.child``).
    """

    status: str
    cases: dict[str, dict[str, Any]] = field(default_factory=dict)
    load_error: dict[str, Any] | None = None
    skipped: list[str] = field(default_factory=list)
    returncode: int | None = None
    seconds: float = 0.0
    stdout_tail: str = ""
    stderr_tail: str = ""

    def crash_description(self) -> str:
        """``exit code 1`` or ``signal SIGSEGV`` (for a negative return code)."""
        rc = self.returncode
        if rc is None:
            return "no exit status"
        if rc < 0:
            try:
                return f"signal {signal.Signals(-rc).name}"
            except ValueError:
                return f"signal {-rc}"
        return f"exit code {rc}"


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    # Torch's OpenMP threads busy-wait: one thread, passive, on a shared 2-core machine.
    env.update(OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", OMP_WAIT_POLICY="PASSIVE", MPLBACKEND="Agg",
               COURSE_IL_FAST="1", PYTHONHASHSEED="0", PYTHONUNBUFFERED="1", TQDM_DISABLE="1")
    # The child must import the same course_il and autograder as the parent, installed or not.
    roots = {str(Path(course_il.__file__).resolve().parent.parent), str(Path(autograder.core.__file__).resolve().parent.parent)}
    env["PYTHONPATH"] = os.pathsep.join([*sorted(roots), *filter(None, [env.get("PYTHONPATH")])])
    return env


def _limits(memory_mb: int | None):  # -> preexec_fn
    def apply() -> None:
        import resource

        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))  # a segfault must not leave a core file
        if memory_mb:
            limit = int(memory_mb) * 1024 * 1024
            resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    return apply


def _tail(path: Path) -> str:
    try:
        with path.open("rb") as f:
            f.seek(0, os.SEEK_END)
            size = f.tell()
            f.seek(max(0, size - _TAIL))
            return f.read().decode("utf-8", "replace")
    except OSError:
        return ""


def run_probes(
    notebook: str | Path,
    exercise_id: str,
    cases: tuple[str, ...],
    timeout: float = DEFAULT_TIMEOUT,
    memory_mb: int | None = DEFAULT_MEMORY_MB,
    *,
    salt: int = 0,
) -> ProbeRun:
    """Load ``notebook`` in a child process and run the probes of ``exercise_id`` for ``cases``.

    The child stops at the first case whose probe raises (grading is all-or-nothing).
    ``salt`` (``autograder.core.set_probe_salt``) shifts every probe seed; 0 keeps the stored cases.
    """
    if timeout <= 0:
        raise ValueError(f"timeout must be > 0 seconds, got {timeout}")
    notebook = Path(notebook).resolve()
    with tempfile.TemporaryDirectory(prefix="course_il_grade_") as tmp:
        tmpdir = Path(tmp)
        spec = tmpdir / "spec.json"
        result = tmpdir / "result.json"
        out, err = tmpdir / "stdout.txt", tmpdir / "stderr.txt"
        spec.write_text(json.dumps({"notebook": str(notebook), "exercise": exercise_id, "cases": list(cases), "salt": int(salt)}))
        t0 = time.perf_counter()
        with out.open("wb") as fout, err.open("wb") as ferr:
            proc = subprocess.Popen(
                [sys.executable, "-m", "autograder.grading.child", str(spec), str(result)],
                cwd=str(notebook.parent),
                env=_child_env(),
                stdin=subprocess.DEVNULL,
                stdout=fout,
                stderr=ferr,
                start_new_session=True,  # its own process group: a timeout kills grandchildren too
                preexec_fn=_limits(memory_mb),
            )
            try:
                returncode = proc.wait(timeout=timeout)
                timed_out = False
            except subprocess.TimeoutExpired:
                timed_out = True
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                returncode = proc.wait()
            finally:
                # leftovers of the child's group (a student's subprocess) do not outlive the grading
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except (ProcessLookupError, PermissionError):
                    pass
        seconds = time.perf_counter() - t0
        run = ProbeRun(status="crashed", returncode=returncode, seconds=seconds, stdout_tail=_tail(out), stderr_tail=_tail(err))
        payload: dict[str, Any] | None = None
        if result.exists():
            try:
                payload = json.loads(result.read_text(encoding="utf-8"))
            except (json.JSONDecodeError, UnicodeDecodeError):
                payload = None
        if payload is not None:
            run.cases = payload.get("cases", {})
            run.load_error = payload.get("load_error")
            run.skipped = [str(m) for m in payload.get("skipped", []) if isinstance(m, str)]
        if timed_out:
            run.status = "timeout"
        elif run.load_error is not None:
            run.status = "load_error"
        elif payload is not None and payload.get("finished"):
            run.status = "ok"
        return run
