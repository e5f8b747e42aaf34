"""One exercise's process tree: a supervisor, the worker that runs the student's code, the sweep.

``supervise(spec, fds)`` runs in a process of its own (forked by the zygote, or a
fresh ``python -m autograder.grading.supervisor SPEC.json``) and never returns::

    supervisor S ──fork──> init I ──fork──> worker W (limits, isolation, the probes)

* **Nothing W starts outlives it.** As root, S calls ``unshare(CLONE_NEWPID)``
  and forks I, the init of a new PID namespace: when I has seen W end it kills
  every process of the namespace (``kill(-1, SIGKILL)``) and, when I exits, the
  kernel kills whatever is left. Elsewhere on Linux, S is I and marks itself a
  child subreaper (``prctl(PR_SET_CHILD_SUBREAPER)``): orphans of W, detached ones
  too (``start_new_session=True``, a double fork), are reparented to it, and it
  kills and reaps every descendant it finds in ``/proc``. Without ``prctl``
  (macOS) it kills W's process group only: a process that left the group (a new
  session) can survive there.
* **Limits.** W gets ``RLIMIT_AS`` (``memory_mb``), ``RLIMIT_FSIZE`` (no file,
  stdout and stderr included, beyond ``FILE_LIMIT_MB``), no core files, its own
  process group, stdin from ``/dev/null``. I enforces the wall-clock ``timeout``
  with SIGKILL, which no student code can catch or ignore.
* **Isolation** (``spec["isolate"]``, root only): W enters a mount namespace in
  which every path of ``spec["hide"]`` is covered by an empty, mode-000 tmpfs (a
  file by an empty mode-000 file) and ``/proc`` shows only its own PID namespace;
  it drops to ``spec["uid"]``/``spec["gid"]`` with no supplementary groups and
  ``RLIMIT_NPROC``, works in an empty directory that holds only a copy of the
  notebook, with a scrubbed environment (``HOME`` is that directory), in a
  network namespace of its own (no network) where the kernel allows one. Before any
  student code runs it checks, as that uid, that no hidden path is readable, and
  reports on a pipe of its own that the student's code never sees.

What I reports on the ``status`` pipe (JSON lines): ``{"pid": S}`` first, then
``{"returncode", "timed_out", "seconds", "setup_error", "leftovers"}``;
``leftovers`` counts the processes W left behind (killed).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import json
import os
import select
import signal
import sys
import time
from pathlib import Path
from typing import Any, NoReturn

from autograder.limits import CHILD_ENV

FILE_LIMIT_MB = 256  # largest file (stdout, stderr, results) a worker may write
NPROC_LIMIT = 256  # processes and threads of the grading uid (isolate=True only)
SWEEP_SECONDS = 5.0  # how long the sweep keeps killing what a fork loop keeps starting

_PR_SET_CHILD_SUBREAPER = 36
_CLONE_NEWNS = 0x00020000
_CLONE_NEWIPC = 0x08000000
_CLONE_NEWNET = 0x40000000
_CLONE_NEWPID = 0x20000000
_MS_RDONLY, _MS_NOSUID, _MS_NODEV, _MS_NOEXEC = 1, 2, 4, 8
_MS_BIND, _MS_REC, _MS_PRIVATE = 4096, 16384, 1 << 18

_libc: Any = None


def _c() -> Any:
    """libc through ctypes (Linux), or None."""
    global _libc
    if _libc is None and sys.platform.startswith("linux"):
        _libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
    return _libc


def _check(rc: int, what: str) -> None:
    if rc != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"{what}: {os.strerror(err)}")


def set_subreaper() -> bool:
    """Make this process a child subreaper (Linux): orphaned descendants are reparented to it."""
    libc = _c()
    if libc is None:
        return False
    return libc.prctl(_PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) == 0


def unshare(flags: int) -> None:
    """``unshare(2)``; raises ``OSError`` (not root, no namespaces, not Linux)."""
    libc = _c()
    if libc is None:
        raise OSError(errno.ENOSYS, "unshare: not Linux")
    _check(libc.unshare(flags), "unshare")


def mount(source: str, target: str, fstype: str | None, flags: int, data: str | None = None) -> None:
    libc = _c()
    if libc is None:
        raise OSError(errno.ENOSYS, "mount: not Linux")
    enc = lambda s: s.encode() if s is not None else None  # noqa: E731
    _check(libc.mount(enc(source), enc(target), enc(fstype), ctypes.c_ulong(flags), enc(data)), f"mount {target}")


# ------------------------------------------------------------------ finding and killing descendants


def _parents() -> dict[int, int]:
    """pid -> ppid of every process /proc shows."""
    out: dict[int, int] = {}
    try:
        names = os.listdir("/proc")
    except OSError:
        return out
    for name in names:
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat", "rb") as f:
                stat = f.read()
        except OSError:
            continue
        # "pid (comm) state ppid ...": comm may hold spaces and parentheses
        fields = stat[stat.rfind(b")") + 2:].split()
        if len(fields) > 1:
            out[int(name)] = int(fields[1])
    return out


def descendants(pid: int) -> list[int]:
    """Every live descendant of ``pid`` (from ``/proc``; empty where there is no ``/proc``)."""
    children: dict[int, list[int]] = {}
    for child, parent in _parents().items():
        children.setdefault(parent, []).append(child)
    found, todo = [], list(children.get(pid, []))
    while todo:
        p = todo.pop()
        found.append(p)
        todo += children.get(p, [])
    return found


def _reap() -> list[int]:
    """Collect every child that has ended (without blocking); their pids."""
    pids = []
    while True:
        try:
            pid, _ = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return pids
        if pid == 0:
            return pids
        pids.append(pid)


def _kill(pid: int, sig: int = signal.SIGKILL, *, group: bool = False) -> None:
    """``kill`` (``killpg`` with ``group``) a process that may be gone already."""
    try:
        (os.killpg if group else os.kill)(pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def die_with_parent(sig: int) -> None:
    """Linux: have the kernel send ``sig`` to this process when its parent dies (even by SIGKILL); safe in a
    ``preexec_fn`` (libc from the loaded process, no library search)."""
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, int(sig), 0, 0, 0)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass


def sweep(pid: int | None = None, seconds: float = SWEEP_SECONDS) -> int:
    """Kill and reap every descendant of ``pid`` (this process), until none is left; how many were killed.

    Meant for a subreaper, to which the orphans are reparented as their parents die.
    """
    pid = os.getpid() if pid is None else pid
    _reap()  # children that ended by themselves (never waited for): none was left running
    killed: set[int] = set()
    deadline = time.monotonic() + seconds
    while True:
        found = descendants(pid)
        if not found:
            break
        for p in found:
            _kill(p)
        killed.update(found)
        _reap()
        if time.monotonic() > deadline:
            break
        time.sleep(0.002)
    _reap()
    return len(killed)


def _sweep_namespace(seconds: float = SWEEP_SECONDS) -> int:
    """As init of a PID namespace: kill every other process of it and reap them; how many (not counting
    those that had ended by themselves, never waited for)."""
    _reap()
    reaped = 0
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            os.kill(-1, signal.SIGKILL)  # in a PID namespace: all of its processes but init
        except ProcessLookupError:
            pass
        try:
            pid, _ = os.waitpid(-1, 0)
        except ChildProcessError:
            break
        if pid:
            reaped += 1
    return reaped


# ------------------------------------------------------------------ the supervisor and its init


def _write_line(fd: int, doc: dict[str, Any]) -> None:
    try:
        os.write(fd, (json.dumps(doc) + "\n").encode())
    except OSError:
        pass  # the parent is gone: nothing to tell


def _close(*fds: int | None) -> None:
    for fd in fds:
        if fd is not None:
            try:
                os.close(fd)
            except OSError:
                pass


def supervise(spec: dict[str, Any], fds: dict[str, int]) -> NoReturn:
    """Run one exercise's worker under supervision and report on ``fds["status"]``; never returns.

    ``fds``: ``status`` (write end of the parent's pipe), ``stdout``, ``stderr``
    (the worker's output files). ``spec``: see ``autograder.grading.sandbox``.
    """
    try:
        for sig in (signal.SIGCHLD, signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGPIPE):
            signal.signal(sig, signal.SIG_DFL)
        try:
            os.setsid()  # away from the terminal's Ctrl-C and the zygote's group
        except OSError:
            pass
        _write_line(fds["status"], {"pid": os.getpid()})
        if spec.get("pidns"):
            try:
                unshare(_CLONE_NEWPID)
            except OSError:
                pass
            else:
                init = os.fork()
                if init == 0:
                    _init(spec, fds, in_namespace=True)
                _close(fds["status"], fds["stdout"], fds["stderr"])
                while True:
                    try:
                        os.waitpid(init, 0)
                        break
                    except InterruptedError:
                        continue
                    except ChildProcessError:
                        break
                os._exit(0)
        set_subreaper()
        _init(spec, fds, in_namespace=False)
    except BaseException as exc:  # a bug here must still answer the parent
        _write_line(fds["status"], {"returncode": None, "timed_out": False, "seconds": 0.0, "leftovers": 0,
                                    "setup_error": f"the grading supervisor failed: {type(exc).__name__}: {exc}"})
        os._exit(70)


def _wait(pid: int, deadline: float) -> int | None:
    """Wait for the child ``pid`` until ``deadline`` (monotonic); its wait status, or None on timeout."""
    pidfd = None
    if hasattr(os, "pidfd_open"):
        try:
            pidfd = os.pidfd_open(pid)
        except OSError:
            pidfd = None
    try:
        while True:
            done, status = os.waitpid(pid, os.WNOHANG)
            if done:
                return status
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            if pidfd is not None:
                select.select([pidfd], [], [], left)
            else:
                time.sleep(min(left, 0.01))
    finally:
        _close(pidfd)


def _read_setup(fd: int, deadline: float) -> str:
    """What the worker said about its setup: "" (all fine, before any student code) or an error."""
    chunks = []
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            return "the worker did not finish its setup in time"
        ready, _, _ = select.select([fd], [], [], left)
        if not ready:
            continue
        chunk = os.read(fd, 65536)
        if not chunk:
            break
        chunks.append(chunk)
    text = b"".join(chunks).decode("utf-8", "replace")
    if text == "ok":
        return ""
    return text or "the worker ended during its setup"


def _init(spec: dict[str, Any], fds: dict[str, int], in_namespace: bool) -> NoReturn:
    status_fd = fds["status"]
    setup_r, setup_w = os.pipe()
    t0 = time.monotonic()
    worker = os.fork()
    if worker == 0:
        _close(setup_r, status_fd)
        _worker(spec, fds, setup_w)
    _close(setup_w, fds["stdout"], fds["stderr"])
    deadline = t0 + float(spec["timeout"])
    setup_error = _read_setup(setup_r, deadline)
    _close(setup_r)
    status = _wait(worker, deadline) if not setup_error else None
    timed_out = status is None and not setup_error
    if status is None:
        if not in_namespace:
            _kill(worker, group=True)
        _kill(worker)
        _, status = os.waitpid(worker, 0)
    seconds = time.monotonic() - t0
    if in_namespace:
        leftovers = _sweep_namespace()
    else:
        _kill(worker, group=True)  # the worker's own group first (the only sweep where there is no /proc)
        leftovers = sweep()
    returncode = -os.WTERMSIG(status) if os.WIFSIGNALED(status) else os.WEXITSTATUS(status)
    _write_line(status_fd, {"returncode": returncode, "timed_out": timed_out, "seconds": seconds,
                            "setup_error": setup_error or None, "leftovers": leftovers})
    os._exit(0)


# ------------------------------------------------------------------ the worker


def clean_env(home: str) -> dict[str, str]:
    """The whole environment of an isolated worker: no secrets, ``CHILD_ENV``, ``HOME`` = its directory."""
    keep = {k: os.environ[k] for k in ("PATH", "LANG", "LC_ALL", "TZ", "PYTHONPATH", "VIRTUAL_ENV") if k in os.environ}
    return {**keep, "HOME": home, "TMPDIR": home, "USER": "grader", **CHILD_ENV, "MPLCONFIGDIR": home,
            "PYTHONDONTWRITEBYTECODE": "1"}


def _hide(paths: list[str], blank: str) -> None:
    """Cover each path by an empty mode-000 tmpfs (a directory) or ``blank`` (a file); in this mount namespace."""
    for p in paths:
        if not os.path.lexists(p):
            continue
        if os.path.isdir(p):
            mount("none", p, "tmpfs", _MS_RDONLY | _MS_NOSUID | _MS_NODEV | _MS_NOEXEC, "mode=000,size=4k")
        else:
            mount(blank, p, None, _MS_BIND)


def _isolate(spec: dict[str, Any]) -> None:
    """As root: mount namespace, hidden paths, a private /proc, then drop to the grading uid."""
    hide = [str(p) for p in spec.get("hide", [])]
    mounted = False
    try:
        unshare(_CLONE_NEWNS)
        mount("none", "/", None, _MS_REC | _MS_PRIVATE)  # nothing mounted here reaches the host
        mounted = True
    except OSError as exc:
        if hide:  # fall back on permissions: checked below, as the grading uid
            sys.stderr.write(f"note: no mount namespace ({exc}); relying on file permissions to hide {hide}\n")
    try:  # no network (only a loopback that is down) and no System V IPC shared with other gradings
        unshare(_CLONE_NEWNET | _CLONE_NEWIPC)
    except OSError as exc:
        sys.stderr.write(f"note: no network namespace ({exc}): the student's code keeps the network\n")
    if mounted:
        _hide(hide, spec["blank"])
        if spec.get("pidns"):
            try:  # only this namespace's processes: no other grading's working directory through /proc/PID/cwd
                mount("proc", "/proc", "proc", _MS_NOSUID | _MS_NODEV | _MS_NOEXEC)
            except OSError:
                pass
    os.chdir(spec["workdir"])
    uid, gid = int(spec["uid"]), int(spec["gid"])
    os.setgroups([])
    os.setgid(gid)
    os.setuid(uid)
    if os.getuid() != uid or os.geteuid() != uid:
        raise OSError(f"could not drop to uid {uid}")
    import resource

    resource.setrlimit(resource.RLIMIT_NPROC, (NPROC_LIMIT, NPROC_LIMIT))
    os.environ.clear()
    os.environ.update(clean_env(spec["workdir"]))
    for p in hide:
        if os.path.lexists(p) and (os.access(p, os.R_OK) or (os.path.isdir(p) and os.access(p, os.X_OK))):
            raise PermissionError(f"{p} is readable by uid {uid}: it cannot be hidden here (no mount namespace); "
                                  "make it unreadable to that uid (chmod o-rwx) or grade in a container")


def _worker(spec: dict[str, Any], fds: dict[str, int], setup_w: int) -> NoReturn:
    code = 70
    try:
        try:
            # Python's own dispositions, as in the student's notebook: a write to a closed pipe raises
            # BrokenPipeError (the supervisor's default, so that it dies with a grader that is gone)
            signal.signal(signal.SIGPIPE, signal.SIG_IGN)
            os.setpgid(0, 0)
            devnull = os.open(os.devnull, os.O_RDONLY)
            os.dup2(devnull, 0)
            os.dup2(fds["stdout"], 1)
            os.dup2(fds["stderr"], 2)
            _close(devnull, fds["stdout"], fds["stderr"])
            import resource

            resource.setrlimit(resource.RLIMIT_CORE, (0, 0))  # a segfault must not leave a core file
            limit = FILE_LIMIT_MB * 1024 * 1024
            resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
            if spec.get("isolate"):
                _isolate(spec)
            else:
                os.chdir(spec["workdir"])
                if spec.get("env") is not None:
                    os.environ.clear()
                    os.environ.update(spec["env"])
            if spec.get("memory_mb"):
                mem = int(spec["memory_mb"]) * 1024 * 1024
                resource.setrlimit(resource.RLIMIT_AS, (mem, mem))
        except BaseException as exc:
            os.write(setup_w, f"{type(exc).__name__}: {exc}".encode())
            os._exit(70)
        os.write(setup_w, b"ok")
        os.close(setup_w)  # from here on the student's code runs: it never sees this pipe
        from autograder.grading import child

        code = child.run(spec)
    except SystemExit as exc:  # raised outside the probes (they catch it): the student's code ended the worker
        code = exc.code if isinstance(exc.code, int) else 1
    except BaseException:
        import traceback

        traceback.print_exc()
        code = 1
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except BaseException:
            pass
        os._exit(code)


def main(argv: list[str]) -> NoReturn:
    """``python -m autograder.grading.supervisor SPEC.json``: the fresh-interpreter supervisor.

    The file descriptors named by ``spec["fds"]`` are inherited from the parent.
    """
    spec = json.loads(Path(argv[1]).read_text(encoding="utf-8"))
    supervise(spec, {k: int(v) for k, v in spec["fds"].items()})


if __name__ == "__main__":
    main(sys.argv)
