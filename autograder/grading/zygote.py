"""The zygote: one long-lived helper that imports torch, numpy, course_il and the checks once, then forks.

Starting a Python interpreter and importing torch and the kit costs about 1.8 s;
an exercise's probes often take a tenth of that. The zygote pays the imports
once per grading process: ``python -m autograder.grading.zygote FD`` is started
fresh (never forked from the grader, so it holds no expected or reference data
and no state of the grader), imports ``PRELOAD`` and every checks module of
``autograder.contract``, says ``ready`` and then, for every request on its
socket (a JSON spec and three file descriptors: the status pipe, stdout,
stderr), forks one supervisor (``autograder.grading.supervisor.supervise``),
which forks the worker that applies the limits and the isolation and runs the
probes. A forked worker is a copy of the zygote, so each exercise starts from the
same clean state: a student's monkeypatch of torch in one exercise is gone in the
next.

The zygote is single-threaded (torch with one thread, nothing else started), a
child subreaper, and kills any orphan that a dead supervisor left with it. It
exits when the grader closes the socket (the grader exited).

Client side: ``get()`` returns this process's ``Zygote`` (started on first use,
restarted if it died; None where it cannot run: then the caller uses a fresh
interpreter per exercise).
"""

from __future__ import annotations

import atexit
import json
import os
import select
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any

from autograder.limits import SAFE_PATH

# what the workers would import anyway (torch._dynamo: an optimizer's first step, about a second);
# the checks modules come from the contract, and every module of PRELOAD_PACKAGES
PRELOAD = (
    "numpy", "numpy.fft", "torch", "torch.nn", "torch.optim", "torch.nn.functional", "torch._dynamo",
    "course_il", "course_il.exercises", "course_il.data", "course_il.evaluate", "course_il.train",
    "course_il.recipe", "course_il.rollout", "course_il.interactive", "autograder.core", "autograder.contract",
    "autograder.grading.child", "autograder.grading.supervisor", "IPython.core.inputtransformer2",
)
PRELOAD_PACKAGES = ("course_il.envs", "course_il.experts", "course_il.policies")
READY = b"ready"
START_SECONDS = 120.0  # how long the client waits for the zygote's imports
_MAX_SPEC = 1 << 20


def preload() -> list[str]:
    """Import ``PRELOAD`` and the checks modules; one torch thread. The names that failed to import."""
    import importlib
    import warnings

    failed = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import pkgutil

        names = list(PRELOAD)
        for package in PRELOAD_PACKAGES:
            try:
                mod = importlib.import_module(package)
            except Exception:
                failed.append(package)
                continue
            names += [info.name for info in pkgutil.iter_modules(mod.__path__, package + ".")]
        for name in names:
            try:
                importlib.import_module(name)
            except Exception:
                failed.append(name)
        import torch

        torch.set_num_threads(1)
        try:
            torch.set_num_interop_threads(1)
        except RuntimeError:
            pass
        from autograder import contract

        for module in sorted({ex.checks for ex in contract.exercises()}):
            importlib.import_module(module)
    return failed


def _warm(exercise_id: Any, warmed: set[str]) -> None:
    """Before the first child of a checks module: its ``warm()`` (the integration probe's expert
    demonstrations, ``autograder.core.integration_demos``), so every child starts with them in memory.
    Trusted code of the kit, no student code; a failure only leaves the child to do the work itself."""
    try:
        from autograder import contract

        module = contract.get(str(exercise_id)).module()
    except Exception:
        return
    if module.__name__ in warmed:
        return
    warmed.add(module.__name__)
    warm = getattr(module, "warm", None)
    if callable(warm):
        try:
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                warm()
        except Exception:
            pass


def serve(fd: int) -> None:
    """The zygote's loop on the socket ``fd`` (inherited from the grader)."""
    from autograder.grading import supervisor

    sock = socket.socket(fileno=fd)
    preload()
    supervisor.set_subreaper()
    signal.signal(signal.SIGCHLD, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the grader decides when to stop (it closes the socket)
    sock.sendall(READY)
    active: set[int] = set()
    warmed: set[str] = set()
    while True:
        ready, _, _ = select.select([sock], [], [], 0.25)  # reaps ended supervisors soon
        ended = supervisor._reap()
        if ended:
            active.difference_update(ended)
            # an orphan reparented to the zygote: a supervisor died before its sweep
            orphans = [p for p, parent in supervisor._parents().items() if parent == os.getpid() and p not in active]
            for p in orphans:
                supervisor._kill(p)
        if not ready:
            continue
        try:
            msg, fds, _, _ = socket.recv_fds(sock, _MAX_SPEC, 3)
        except OSError:
            break
        if not msg or len(fds) != 3:  # the grader closed the socket, or a request without its three descriptors
            supervisor._close(*fds)
            if not msg:
                break
            continue
        spec = json.loads(msg)
        _warm(spec.get("exercise"), warmed)
        pid = os.fork()
        if pid == 0:
            sock.close()
            supervisor.supervise(spec, dict(zip(("status", "stdout", "stderr"), fds)))
        active.add(pid)
        supervisor._close(*fds)
    # the grader is gone: nothing of ours may stay
    for pid in active:
        supervisor._kill(pid)
    supervisor.sweep()


# ------------------------------------------------------------------ the grader's side


class ZygoteError(RuntimeError):
    """The zygote could not start (its imports failed) or died."""


class Zygote:
    """The grader's handle on its zygote: ``submit(spec, fds)`` forks one supervised worker."""

    def __init__(self, env: dict[str, str]):
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self._log = tempfile.TemporaryFile()
        try:
            self.proc = subprocess.Popen(
                [sys.executable, *SAFE_PATH, "-m", "autograder.grading.zygote", str(theirs.fileno())],
                pass_fds=[theirs.fileno()], env=env, stdin=subprocess.DEVNULL, stdout=self._log, stderr=self._log,
                start_new_session=True,  # a Ctrl-C in the terminal reaches the grader, which then closes the socket
            )
        finally:
            theirs.close()
        self.sock = ours
        self.owner = os.getpid()
        self.lock = threading.Lock()
        ours.settimeout(START_SECONDS)
        try:
            msg = ours.recv(64)
        except OSError as exc:
            msg = b""
            why = str(exc)
        else:
            why = "it exited"
        if msg != READY:
            self.close()
            raise ZygoteError(f"the grading zygote did not start ({why}): {self.log_tail()}")
        ours.settimeout(None)

    def log_tail(self, n: int = 2000) -> str:
        try:
            self._log.seek(0)
            return self._log.read().decode("utf-8", "replace")[-n:]
        except (OSError, ValueError):
            return ""

    def alive(self) -> bool:
        return self.proc.poll() is None and self.owner == os.getpid()

    def submit(self, spec: dict[str, Any], status_fd: int, stdout_fd: int, stderr_fd: int) -> None:
        """Ask for one supervised worker; its report arrives on the pipe of ``status_fd``."""
        data = json.dumps(spec).encode()
        with self.lock:
            try:
                socket.send_fds(self.sock, [data], [status_fd, stdout_fd, stderr_fd])
            except OSError as exc:
                raise ZygoteError(f"the grading zygote is gone ({exc})") from None

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


_ZYGOTE: Zygote | None = None
_FAILED: str | None = None
_LOCK = threading.Lock()


def get(env: dict[str, str]) -> Zygote | None:
    """This process's zygote, started on first use (and again if it died); None if it cannot start."""
    global _ZYGOTE, _FAILED
    with _LOCK:
        if _ZYGOTE is not None and _ZYGOTE.alive():
            return _ZYGOTE
        if _ZYGOTE is not None and _ZYGOTE.owner != os.getpid():
            _ZYGOTE = None  # a forked copy of the grader: the zygote belongs to its parent
        if _FAILED is not None:
            return None
        try:
            _ZYGOTE = Zygote(env)
        except (OSError, ZygoteError) as exc:
            _FAILED = str(exc)
            print(f"course-il grade: note: {exc}; each exercise starts a fresh interpreter instead", file=sys.stderr)
            return None
        return _ZYGOTE


def shutdown() -> None:
    """Stop this process's zygote (it also stops by itself when this process exits)."""
    global _ZYGOTE
    with _LOCK:
        if _ZYGOTE is not None and _ZYGOTE.owner == os.getpid():
            _ZYGOTE.close()
        _ZYGOTE = None


atexit.register(shutdown)


if __name__ == "__main__":
    serve(int(sys.argv[1]))
    os._exit(0)
