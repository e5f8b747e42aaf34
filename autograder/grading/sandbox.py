"""Run one exercise's probes on a student's notebook in a supervised child process.

API (the one entry of the process stack: supervisor, zygote and child sit behind it)::

    run_isolated(ProbeSpec(notebook, exercise_id, cases, timeout=60.0, memory_mb=3072,
                           salt=0, isolate=False, hide=())) -> ProbeRun

``ProbeRun.status`` is ``"ok"`` (``cases`` holds one record per case that ran),
``"load_error"`` (``load_error``), ``"timeout"``, ``"crashed"`` (``returncode``,
``crash_description()``) or ``"rejected"`` (``rejected``: why the child's
results could not be accepted). ``leftovers`` counts the processes the child left
behind (all killed). ``salt`` (``autograder.core.set_probe_salt``) shifts every
probe seed; 0 keeps the stored cases.

How a child runs (``autograder.grading.supervisor``, ``autograder.grading.zygote``):

* the child is forked from the *zygote*, a helper started once per grading
  process that has imported torch, numpy, course_il and the checks (Linux; set
  ``COURSE_IL_GRADE_ZYGOTE=0`` for a fresh interpreter per exercise, the default
  on macOS, where forking after importing torch is not safe);
* one torch thread, ``RLIMIT_AS`` = ``memory_mb``, a file-size limit, no stdin,
  a wall-clock ``timeout`` enforced with SIGKILL (a loop that ignores SIGALRM
  ends too), so an exception, an endless loop, a crash (segfault, ``os._exit``,
  ``sys.exit``) or a memory blow-up costs that exercise only;
* nothing it starts outlives it: a PID namespace (root), else a subreaper that
  kills every descendant (Linux), else its process group only (macOS);
* where the platform has no ``fork`` or no ``resource`` module (Windows), or
  with ``COURSE_IL_NO_FORK=1``, the *portable path*: each exercise runs in a
  spawned ``python -m autograder.grading.child``, with its wall-clock timeout
  but without memory or file-size limits, and ``run_isolated`` says so once per
  process on stderr (``portable_reason``); ``isolate=True`` needs the path above;
* ``isolate=True`` (root on Linux only; else ``GradingError``): the student's
  code runs as the unprivileged ``COURSE_IL_GRADE_UID`` (default 65534,
  ``nobody``; ``COURSE_IL_GRADE_GID``), in an empty directory that holds only a
  copy of the notebook, with a scrubbed environment (the zygote too starts
  without the grader's ``*_TOKEN``, ``*SECRET*``, ... variables: a forked
  child's memory holds its initial environment), the paths in ``hide`` and
  the submission's own folder covered by empty unreadable mounts (or, without
  mount namespaces, refused unless that uid cannot read them), and a results
  directory only that uid may write, without network (a network namespace of its
  own). Keep a class's submissions in a folder the grading uid cannot read
  (``chmod 700 submissions``), or a student's code can read another student's
  notebook. The Python installation must be readable by that uid for anything
  the zygote did not import already (a pyenv under ``/root`` is not). What stays
  outside: the kernel (an exploit escapes any of this), CPU time of the machine
  beyond the timeout, what one student's code leaves in ``/tmp`` or ``/dev/shm``
  for a later one (the same uid), and ``RLIMIT_NPROC``, which counts every
  process of that uid (parallel gradings share it); a container (Gradescope's, a
  JupyterHub grader pod) adds the boundary this process machinery cannot.

The child writes its probes' plain data as JSON; the parent reads at most
``RESULT_LIMIT`` bytes of it, never through a symbolic link, and
``validate_result`` checks its shape before any judge sees it: anything else is
``"rejected"``, that exercise's failure and no one else's. The parent never
runs student code. Without ``isolate`` the child runs as the grader's user and
could write any data it likes: that path contains *mistakes*, it is no security
boundary against a student who sets out to cheat.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import autograder.core
import course_il
from autograder.limits import CHILD_ENV, DEFAULT_MEMORY_MB, DEFAULT_TIMEOUT, SAFE_PATH, GradingError

_TAIL = 3000  # characters of the child's stdout/stderr kept for a crash report
RESULT_LIMIT = 20 * 1024 * 1024  # bytes of results JSON the parent reads at most
GRACE = 20.0  # seconds past the timeout the parent waits for the supervisor's report
# seconds the supervisor may take to say it started: the zygote forks one request at a time, and warms a
# checks module (its integration demonstrations, seconds) before the first exercise of that module
QUEUE = 120.0
DEFAULT_UID = 65534  # nobody
_ERROR_FIELDS = {"exception": str, "message": str, "memory": bool, "hint": (str, type(None)),
                 "student_line": (str, type(None)), "student_cell": (str, type(None)), "traceback": str}
_LOAD_ERROR_FIELDS = {"message": str, "cell_index": (int, type(None)), "grade_id": (str, type(None)),
                      "lineno": (int, type(None)), "line": (str, type(None))}


@dataclass
class ProbeRun:
    """What came back from one child process.

    ``status``: ``"ok"`` (see ``cases``), ``"load_error"``, ``"timeout"``, ``"crashed"``
    or ``"rejected"`` (``rejected`` says why). ``cases`` maps each case that ran to
    ``{"status": "ok", "data": ...}`` or ``{"status": "error", "exception", "message",
    "memory", "hint", "student_line", "student_cell", "traceback"}`` (see
    ``autograder.grading.child``).
    """

    status: str
    cases: dict[str, dict[str, Any]] = field(default_factory=dict)
    load_error: dict[str, Any] | None = None
    skipped: list[str] = field(default_factory=list)
    returncode: int | None = None
    seconds: float = 0.0
    stdout_tail: str = ""
    stderr_tail: str = ""
    rejected: str | None = None
    leftovers: int = 0
    """processes the child left behind (killed after it ended)"""

    def leftover_note(self) -> str:
        """A sentence for the feedback when the child left processes behind ("" when it left none)."""
        if not self.leftovers:
            return ""
        n = self.leftovers
        return (f"note: your code left {n} process{'es' if n > 1 else ''} running after the exercise "
                f"({'they were' if n > 1 else 'it was'} killed): wait for the processes you start")

    def crash_description(self) -> str:
        """``exit code 1`` or ``signal SIGSEGV`` (for a negative return code)."""
        return exit_description(self.returncode)


def exit_description(rc: int | None) -> str:
    """A process's return code in words: ``exit code 1``, ``signal SIGSEGV`` (negative), ``no exit status``."""
    if rc is None:
        return "no exit status"
    if rc < 0:
        try:
            return f"signal {signal.Signals(-rc).name}"
        except ValueError:
            return f"signal {-rc}"
    return f"exit code {rc}"


@dataclass(frozen=True)
class ProbeSpec:
    """One exercise for ``run_isolated``: the probes of ``exercise_id`` for ``cases`` on ``notebook``, within
    ``timeout`` wall-clock seconds and ``memory_mb`` of address space (None: no limit); ``salt``
    (``autograder.core.set_probe_salt``) shifts every probe seed, 0 keeps the stored cases; ``isolate`` runs
    the student's code as an unprivileged user with ``hide`` unreadable (see the module docstring)."""

    notebook: str | Path
    exercise_id: str
    cases: tuple[str, ...]
    timeout: float = DEFAULT_TIMEOUT
    memory_mb: int | None = DEFAULT_MEMORY_MB
    salt: int = 0
    isolate: bool = False
    hide: tuple[Path, ...] = ()


# ------------------------------------------------------------------ validating what a child wrote


class MalformedResult(ValueError):
    """The child's results file is not what a child of the grader writes."""


def _is_json_value(value: Any, depth: int = 0) -> bool:
    if depth > 64:
        return False
    if value is None or isinstance(value, (bool, int, str)):
        return True
    if isinstance(value, float):
        return True  # NaN and infinities are data too (a student's NaN loss)
    if isinstance(value, list):
        return all(_is_json_value(v, depth + 1) for v in value)
    if isinstance(value, dict):
        return all(isinstance(k, str) and _is_json_value(v, depth + 1) for k, v in value.items())
    return False


def _fields(record: dict[str, Any], spec: dict[str, Any], what: str) -> None:
    extra = sorted(set(record) - set(spec) - {"status"})
    if extra:
        raise MalformedResult(f"{what} has unknown fields {', '.join(map(repr, extra[:5]))}")
    for name, kind in spec.items():
        if name not in record:
            raise MalformedResult(f"{what} lacks the field {name!r}")
        value = record[name]
        if not isinstance(value, kind) or (kind is str and len(value) > 200_000):
            raise MalformedResult(f"{what}: the field {name!r} is {type(value).__name__}, not of the expected type")


def validate_result(payload: Any, cases: tuple[str, ...] | list[str]) -> dict[str, Any]:
    """Check the shape of a child's results; return them, or raise ``MalformedResult`` saying what is wrong.

    A JSON object with ``cases`` (a dict whose keys are requested cases only, each
    record ``{"status": "ok", "data": {...}}`` or an ``"error"`` record with its
    string fields), ``finished`` (bool), ``skipped`` (strings), or with
    ``load_error`` alone. The cases present must be the first ones requested, and a
    finished run must have run them all unless one of them raised.
    """
    if not isinstance(payload, dict):
        raise MalformedResult(f"the results are a JSON {type(payload).__name__}, not an object")
    unknown = sorted(set(payload) - {"cases", "finished", "skipped", "load_error"})
    if unknown:
        raise MalformedResult(f"the results have unknown keys {', '.join(map(repr, unknown[:5]))}")
    if "load_error" in payload:
        err = payload["load_error"]
        if not isinstance(err, dict):
            raise MalformedResult("load_error is not an object")
        _fields(err, _LOAD_ERROR_FIELDS, "load_error")
        if set(payload) != {"load_error"}:
            raise MalformedResult("the results hold a load error and probe results")
        return {"cases": {}, "finished": False, "skipped": [], "load_error": err}
    missing = [k for k in ("cases", "finished") if k not in payload]
    if missing:
        raise MalformedResult(f"the results lack {' and '.join(map(repr, missing))}")
    recs = payload["cases"]
    if not isinstance(recs, dict):
        raise MalformedResult(f"'cases' is a {type(recs).__name__}, not an object")
    strange = [c for c in recs if c not in cases]
    if strange:
        shown = ", ".join(repr(c[:40]) for c in strange[:5])
        raise MalformedResult(f"the results hold cases that were not asked for ({shown}; asked: {', '.join(cases)})")
    if list(recs) != list(cases)[: len(recs)]:
        raise MalformedResult(f"the cases are not the first ones asked for, in order ({', '.join(recs)})")
    for case, rec in recs.items():
        if not isinstance(rec, dict):
            raise MalformedResult(f"the record of case {case!r} is a {type(rec).__name__}, not an object")
        if rec.get("status") == "ok":
            if set(rec) != {"status", "data"}:
                raise MalformedResult(f"the record of case {case!r} has fields {sorted(rec)}, not status and data")
            if not isinstance(rec["data"], dict) or not _is_json_value(rec["data"]):
                raise MalformedResult(f"the probe data of case {case!r} are not a JSON object of plain values")
        elif rec.get("status") == "error":
            _fields(rec, _ERROR_FIELDS, f"the error record of case {case!r}")
        else:
            raise MalformedResult(f"the record of case {case!r} has status {str(rec.get('status'))[:40]!r}, "
                                  "not 'ok' or 'error'")
    finished = payload.get("finished", False)
    if not isinstance(finished, bool):
        raise MalformedResult("'finished' is not true or false")
    skipped = payload.get("skipped", [])
    if not isinstance(skipped, list) or not all(isinstance(m, str) for m in skipped):
        raise MalformedResult("'skipped' is not a list of strings")
    if finished and len(recs) < len(cases) and not any(r["status"] == "error" for r in recs.values()):
        raise MalformedResult(f"the run says it finished but ran only {len(recs)} of {len(cases)} cases")
    return {"cases": recs, "finished": finished, "skipped": skipped, "load_error": None}


def read_result(path: Path, limit: int = RESULT_LIMIT) -> Any | None:
    """The parsed JSON of a child's results file; None when there is none. ``MalformedResult`` when it is
    not a plain file (a link, a pipe), larger than ``limit`` bytes, not UTF-8 or not JSON."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0))
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise MalformedResult(f"the results file cannot be opened ({exc.strerror}: a link or not a file)") from None
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())
        if not stat.S_ISREG(st.st_mode) or st.st_nlink != 1:
            raise MalformedResult("the results file is not a plain file")
        if st.st_size > limit:
            raise MalformedResult(f"the results file has {st.st_size / 1e6:.0f} MB, more than the {limit / 1e6:.0f} MB "
                                  "a grading child ever writes")
        raw = f.read(limit + 1)
    if len(raw) > limit:
        raise MalformedResult(f"the results file has more than {limit / 1e6:.0f} MB")
    try:
        return json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise MalformedResult("the results file is not UTF-8 text") from None
    except RecursionError:
        raise MalformedResult("the results JSON is nested too deeply") from None
    except ValueError as exc:
        raise MalformedResult(f"the results file is not JSON ({str(exc)[:120]})") from None


# ------------------------------------------------------------------ how children are started


def child_env() -> dict[str, str]:
    """This process's environment as a grading child (or the reference process) gets it: one passive torch
    thread, the fast profile, and the same ``course_il`` and ``autograder`` on ``PYTHONPATH``."""
    env = {**os.environ, **CHILD_ENV}
    # The child must import the same course_il and autograder as the parent, installed or not.
    roots = {str(Path(course_il.__file__).resolve().parent.parent), str(Path(autograder.core.__file__).resolve().parent.parent)}
    env["PYTHONPATH"] = os.pathsep.join([*sorted(roots), *filter(None, [env.get("PYTHONPATH")])])
    return env


# What the grader's helper processes (the zygote, a fresh supervisor) keep of its environment: all but the
# variables whose names say they hold a secret. A child forked from one holds that process's initial
# environment in memory (its strings stay on the stack whatever os.environ says later), and an isolated child
# must not find the grader's tokens there; a child that is not isolated gets the grader's whole environment in
# its spec. (Everything else stays: what tunes torch, BLAS and OpenMP must be the same as for `course-il assign`.)
_SECRET_WORDS = ("TOKEN", "SECRET", "PASSWORD", "PASSWD", "CREDENTIAL", "API_KEY", "ACCESS_KEY", "PRIVATE_KEY",
                 "AUTH", "COOKIE", "SESSION")


def _helper_env() -> dict[str, str]:
    """``child_env()`` without the variables whose names say they hold a secret (``*_TOKEN``, ``*_SECRET*``, ...)."""
    return {k: v for k, v in child_env().items() if not any(word in k.upper() for word in _SECRET_WORDS)}


def use_zygote() -> bool:
    """Fork exercise children from the zygote? ``COURSE_IL_GRADE_ZYGOTE=0/1`` decides; default: on Linux."""
    choice = os.environ.get("COURSE_IL_GRADE_ZYGOTE", "").strip()
    if choice in ("0", "1"):
        return choice == "1" and hasattr(os, "fork")
    return hasattr(os, "fork") and sys.platform.startswith("linux")


def portable_reason() -> str | None:
    """Why exercises run in plain spawned processes here (the portable path), or None for the supervised path:
    ``COURSE_IL_NO_FORK=1``, or a platform without ``os.fork`` or the ``resource`` module (Windows)."""
    if os.environ.get("COURSE_IL_NO_FORK", "").strip() == "1":
        return "COURSE_IL_NO_FORK=1"
    if not hasattr(os, "fork"):
        return "this platform has no fork"
    try:
        import resource  # noqa: F401
    except ImportError:
        return "this platform has no resource limits"
    return None


_said_portable = False


def say_portable() -> None:
    """Say once per process, on stderr, that exercises run without the supervisor's limits (portable path)."""
    global _said_portable
    reason = portable_reason()
    if reason is None or _said_portable:
        return
    _said_portable = True
    print(f"note: {reason}: each exercise runs in a spawned Python process, with its time limit but without "
          "memory limits", file=sys.stderr, flush=True)


def _use_pid_namespace() -> bool:
    """A PID namespace per exercise (root on Linux; ``COURSE_IL_GRADE_PIDNS=0`` uses the subreaper sweep)."""
    return sys.platform.startswith("linux") and os.geteuid() == 0 and os.environ.get("COURSE_IL_GRADE_PIDNS") != "0"


def grading_user() -> tuple[int, int]:
    """The (uid, gid) isolated children run as: ``COURSE_IL_GRADE_UID`` / ``COURSE_IL_GRADE_GID``, default nobody."""
    uid = int(os.environ.get("COURSE_IL_GRADE_UID", DEFAULT_UID))
    gid_env = os.environ.get("COURSE_IL_GRADE_GID")
    if gid_env:
        return uid, int(gid_env)
    try:
        import pwd

        return uid, pwd.getpwuid(uid).pw_gid
    except (ImportError, KeyError):
        return uid, uid


def isolation_problem() -> str | None:
    """Why ``isolate=True`` cannot work here (None when it can)."""
    if not sys.platform.startswith("linux") or not hasattr(os, "fork"):
        return f"needs Linux (this is {sys.platform})"
    if portable_reason() is not None:
        return f"needs the supervised child processes, which {portable_reason()} turns off"
    if os.geteuid() != 0:
        return f"needs root to switch to that user (this process runs as uid {os.geteuid()})"
    uid, _ = grading_user()
    if uid == 0:
        return "cannot use uid 0 (COURSE_IL_GRADE_UID must name an unprivileged user)"
    if not use_zygote() and not _reachable_by_others(Path(sys.base_prefix)):
        # a fresh interpreter imports the standard library after dropping to the uid; the zygote has already
        return (f"cannot start Python as that user: {sys.base_prefix} is not readable by other users (e.g. a pyenv "
                "under /root); use the zygote (COURSE_IL_GRADE_ZYGOTE=1) or a Python installed for all users")
    return None


def _reachable_by_others(path: Path) -> bool:
    """Can a user that is neither owner nor group member read ``path`` (and pass through every parent)?"""
    try:
        for p in [*reversed(path.parents), path]:
            if not os.stat(p).st_mode & 0o001:
                return False
        return bool(os.stat(path).st_mode & 0o004)
    except OSError:
        return False


def _isolation_error(problem: str) -> Exception:
    uid, _ = grading_user()
    return GradingError(
        f"isolated grading (the --reference path) runs the student's code as an unprivileged user (uid {uid}) and "
        f"{problem}. Run it as root on Linux (e.g. `sudo course-il grade --reference solutions/ ...`) or inside a "
        "container where you are root (Docker, Gradescope's autograder, a JupyterHub grader pod); "
        "self-grading (`course-il grade` without --reference) needs neither."
    )


def _tail(path: Path) -> str:
    try:
        with path.open("rb") as f:
            f.seek(0, os.SEEK_END)
            size = f.tell()
            f.seek(max(0, size - _TAIL))
            return f.read().decode("utf-8", "replace")
    except OSError:
        return ""


def _abort(pids: list[int]) -> None:
    """Kill a supervisor that did not report in time, and everything under it."""
    from autograder.grading.supervisor import _kill, descendants

    for pid in pids:
        for p in [*descendants(pid), pid]:
            _kill(p)


def _read_status(fd: int, allowance: float) -> tuple[dict[str, Any] | None, bool]:
    """Read the supervisor's JSON lines until it closes the pipe: (its final report or None, stuck), where
    ``stuck`` means it did not finish within ``allowance`` seconds of saying it started (or did not start
    within ``QUEUE`` more): then it is killed, with all it started."""
    import select

    buf, pids, report = b"", [], None
    deadline = time.monotonic() + QUEUE + allowance
    try:
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                _abort(pids)
                return None, True
            ready, _, _ = select.select([fd], [], [], min(left, 1.0))
            if not ready:
                continue
            chunk = os.read(fd, 65536)
            if not chunk:
                return report, False
            buf += chunk
            *lines, buf = buf.split(b"\n")
            for line in lines:
                try:
                    doc = json.loads(line)
                except ValueError:
                    continue
                if "pid" in doc:
                    pids.append(int(doc["pid"]))
                    deadline = time.monotonic() + allowance  # its timeout runs from here
                if "returncode" in doc:
                    report = doc
    except BaseException:  # Ctrl-C while waiting: the child must not outlive the grader
        _abort(pids)
        raise


def _prepare_isolated(root: Path, notebook: Path, uid: int, gid: int) -> tuple[Path, Path, Path]:
    """An empty working directory with a copy of the notebook, and a results directory, both the uid's only."""
    os.chmod(root, 0o711)  # the uid may pass through, not list: the names below are not guessable
    token = secrets.token_hex(12)
    work, out = root / f"w-{token}", root / f"r-{token}"
    for d in (work, out):
        d.mkdir(mode=0o700)
        os.chown(d, uid, gid)
    copy = work / notebook.name
    shutil.copyfile(notebook, copy)
    os.chown(copy, uid, gid)
    blank = root / "blank"  # what a hidden file is covered with
    blank.touch(mode=0o000)
    os.chmod(blank, 0o000)
    return copy, out / "result.json", blank


def _folder_to_hide(notebook: Path, root: Path) -> Path | None:
    """The submission's own folder (its neighbours may be other students' submissions), unless the
    worker needs something inside it (the interpreter, the kit, the grading directory)."""
    folder = notebook.parent
    needed = [root, Path(sys.prefix), Path(sys.base_prefix), Path(course_il.__file__).parent,
              Path(autograder.core.__file__).parent, Path(tempfile.gettempdir())]
    for path in needed:
        path = path.resolve()
        if path == folder or folder in path.parents:
            return None
    return folder


def _run_supervised(spec: dict[str, Any], root: Path, out: Path, err: Path, timeout: float) -> tuple[dict[str, Any] | None, bool]:
    """One exercise under a supervisor (forked by the zygote, else a fresh interpreter): its report and
    whether it was stuck (see ``_read_status``)."""
    status_r, status_w = os.pipe()
    flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC
    fout = ferr = -1
    proc = None
    try:
        fout = os.open(out, flags, 0o600)
        ferr = os.open(err, flags, 0o600)
        zygote = None
        if use_zygote():
            from autograder.grading import zygote as zygote_mod

            zygote = zygote_mod.get(_helper_env())
        submitted = False
        if zygote is not None:
            try:
                zygote.submit(spec, status_w, fout, ferr)
                submitted = True
            except zygote_mod.ZygoteError:
                submitted = False
        if not submitted:  # a fresh interpreter supervises this one exercise
            spec_file = root / "spec.json"
            spec_file.write_text(json.dumps({**spec, "fds": {"status": status_w, "stdout": fout, "stderr": ferr}}))
            proc = subprocess.Popen([sys.executable, *SAFE_PATH, "-m", "autograder.grading.supervisor", str(spec_file)],
                                    env=_helper_env(), stdin=subprocess.DEVNULL, stdout=ferr, stderr=ferr,
                                    pass_fds=(status_w, fout, ferr))
    except BaseException:  # no supervisor: nothing will ever write to the status pipe
        os.close(status_r)
        raise
    finally:
        for fd in (status_w, fout, ferr):
            if fd >= 0:
                os.close(fd)
    try:
        report, stuck = _read_status(status_r, timeout + GRACE)
    finally:
        os.close(status_r)
        if proc is not None:
            proc.wait()
    return report, stuck


def _run_spawned(spec: dict[str, Any], root: Path, out: Path, err: Path) -> dict[str, Any]:
    """The portable path: ``python -m autograder.grading.child`` in a spawned process, killed at its timeout
    (with its process group, where there is one); no limits. A report like the supervisor's."""
    spec_file = root / "spec.json"
    spec_file.write_text(json.dumps(spec), encoding="utf-8")
    group = {"start_new_session": True} if os.name == "posix" else {
        "creationflags": getattr(subprocess, "CREATE_NEW_PROCESS_GROUP", 0)}
    t0 = time.monotonic()
    with open(out, "wb") as fout, open(err, "wb") as ferr:
        proc = subprocess.Popen([sys.executable, *SAFE_PATH, "-m", "autograder.grading.child", str(spec_file),
                                 spec["result"]], cwd=spec["workdir"], env=spec["env"], stdin=subprocess.DEVNULL,
                                stdout=fout, stderr=ferr, **group)
        timed_out = False
        try:
            proc.wait(timeout=spec["timeout"])
        except subprocess.TimeoutExpired:
            timed_out = True
        finally:  # a timeout, a Ctrl-C, or what the child left in its group: nothing outlives the exercise
            if os.name == "posix":
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except (ProcessLookupError, PermissionError):
                    pass
            proc.kill()
            proc.wait()
    return {"returncode": proc.returncode, "timed_out": timed_out, "seconds": time.monotonic() - t0,
            "setup_error": None, "leftovers": 0}


def run_isolated(spec: ProbeSpec) -> ProbeRun:
    """Load ``spec.notebook`` in a supervised child process and run the probes of ``spec.exercise_id`` for
    ``spec.cases``; what came back, validated.

    The child stops at the first case whose probe raises (grading is all-or-nothing). Raises ``GradingError``
    where ``isolate`` is impossible (not root, not Linux) or when a hidden path cannot be hidden.
    """
    exercise_id, cases, timeout, memory_mb, isolate = (spec.exercise_id, spec.cases, spec.timeout, spec.memory_mb,
                                                       spec.isolate)
    if timeout <= 0:
        raise ValueError(f"timeout must be > 0 seconds, got {timeout}")
    notebook = Path(spec.notebook).resolve()
    hidden = [str(Path(p).resolve()) for p in spec.hide]
    uid, gid = grading_user()
    if isolate:
        problem = isolation_problem()
        if problem:
            raise _isolation_error(problem)
    root = Path(tempfile.mkdtemp(prefix="course_il_grade_"))
    try:
        out, err = root / "stdout.txt", root / "stderr.txt"
        if isolate:
            nb_path, result, blank = _prepare_isolated(root, notebook, uid, gid)
            workdir = nb_path.parent
            own = _folder_to_hide(notebook, root)
            if own is not None and str(own) not in hidden:
                hidden.append(str(own))
        else:
            nb_path, result, blank, workdir = notebook, root / "result.json", root / "blank", notebook.parent
        job = {"notebook": str(nb_path), "exercise": exercise_id, "cases": list(cases), "salt": int(spec.salt),
               "result": str(result), "timeout": float(timeout), "memory_mb": int(memory_mb) if memory_mb else None,
               "isolate": bool(isolate), "hide": hidden, "uid": uid, "gid": gid, "workdir": str(workdir),
               "blank": str(blank), "pidns": _use_pid_namespace(),
               "env": None if isolate else child_env()}  # the grader's environment now, not the zygote's
        t0 = time.perf_counter()
        if portable_reason() is not None:
            say_portable()
            report, stuck = _run_spawned(job, root, out, err), False
        else:
            report, stuck = _run_supervised(job, root, out, err, timeout)
        seconds = time.perf_counter() - t0
        report = report or {}
        if report.get("setup_error"):
            raise GradingError(f"the grading sandbox of {exercise_id} could not be set up: {report['setup_error']}")
        run = ProbeRun(status="crashed", returncode=report.get("returncode"), seconds=float(report.get("seconds", seconds)),
                       stdout_tail=_tail(out), stderr_tail=_tail(err), leftovers=int(report.get("leftovers", 0)))
        if not report and not stuck:
            run.stderr_tail += "\n(the grading supervisor ended without a report)"
        try:
            payload = read_result(result)
            checked = validate_result(payload, cases) if payload is not None else None
        except MalformedResult as exc:
            checked = None
            run.rejected = f"the grading process returned malformed results: {exc}"
        if checked is not None:
            run.cases, run.load_error, run.skipped = checked["cases"], checked["load_error"], checked["skipped"]
        if report.get("timed_out") or stuck:
            run.status, run.rejected = "timeout", None
        elif run.rejected is not None:
            run.status = "rejected"
        elif run.load_error is not None:
            run.status = "load_error"
        elif checked is not None and checked["finished"]:
            run.status = "ok"
        return run
    finally:
        shutil.rmtree(root, ignore_errors=True)
