"""The grading sandbox: what a child returns is validated, nothing it starts survives, isolation, the zygote.

The notebooks here are the release of notebook 01 with one exercise cell
replaced (no ``solutions/`` needed): the probe of ``01.mse_bc_loss`` calls the
replaced function, which does the hostile thing.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from autograder.grading import sandbox, supervisor, zygote
from autograder.grading.sandbox import MalformedResult, ProbeSpec, read_result, run_isolated, validate_result
from wrong.build import RELEASE_01, ROOT, replace_cells

LOSS = "01.mse_bc_loss"
CASES = ("visible", "hidden")
SIG = "def mse_bc_loss(policy, obs, act):\n"
linux_root = pytest.mark.skipif(not sys.platform.startswith("linux") or os.geteuid() != 0,
                                reason="needs root on Linux (namespaces, another uid)")


def _notebook(tmp_path: Path, source: str) -> Path:
    return replace_cells(RELEASE_01, tmp_path / "01_behavior_cloning.ipynb", {"mse_bc_loss": source})


def _processes_with(token: str) -> list[int]:
    """Live processes whose command line holds ``token``."""
    found = []
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            cmd = Path(f"/proc/{name}/cmdline").read_bytes()
            state = Path(f"/proc/{name}/stat").read_bytes().rsplit(b")", 1)[1].split()[0]
        except OSError:
            continue
        if token.encode() in cmd and state != b"Z":
            found.append(int(name))
    return found


# ------------------------------------------------------------------ validation (no child)


OK = {"status": "ok", "data": {"main": {"value": 1.5, "nan": float("nan")}}}
ERR = {"status": "error", "exception": "ValueError", "message": "bad", "memory": False, "hint": None,
       "student_line": None, "student_cell": None, "traceback": ""}


def test_valid_results_pass() -> None:
    got = validate_result({"cases": {"visible": OK, "hidden": OK}, "finished": True, "skipped": []}, CASES)
    assert got["cases"]["hidden"] == OK and got["finished"]
    # stopped at the first error: later cases absent
    assert validate_result({"cases": {"visible": ERR}, "finished": True}, CASES)["cases"] == {"visible": ERR}
    # a crash after the first case: not finished, partial
    assert not validate_result({"cases": {"visible": OK}, "finished": False}, CASES)["finished"]
    load = {"message": "SyntaxError", "cell_index": 5, "grade_id": "fit", "lineno": 2, "line": "x"}
    assert validate_result({"load_error": load}, CASES)["load_error"] == load


@pytest.mark.parametrize("payload, says", [
    ([1, 2], "not an object"),
    ({}, "lack 'cases' and 'finished'"),
    ({"cases": {}}, "lack 'finished'"),
    ({"cases": [], "finished": True}, "'cases' is a list"),
    ({"cases": {"visible": OK, "extra": OK}, "finished": True}, "cases that were not asked for"),
    ({"cases": {"hidden": OK}, "finished": False}, "not the first ones asked for"),
    ({"cases": {"visible": "ok"}, "finished": True}, "is a str, not an object"),
    ({"cases": {"visible": {"status": "passed"}}, "finished": False}, "has status 'passed'"),
    ({"cases": {"visible": {"status": "ok", "data": [1]}}, "finished": False}, "not a JSON object"),
    ({"cases": {"visible": {"status": "ok", "data": {}, "score": 3}}, "finished": False}, "not status and data"),
    ({"cases": {"visible": {**ERR, "message": 5}}, "finished": True}, "'message' is int"),
    ({"cases": {"visible": {k: v for k, v in ERR.items() if k != "exception"}}, "finished": True},
     "lacks the field 'exception'"),
    ({"cases": {"visible": OK}, "finished": True}, "ran only 1 of 2 cases"),
    ({"cases": {}, "finished": "yes"}, "'finished' is not true or false"),
    ({"cases": {}, "finished": False, "skipped": [1]}, "'skipped' is not a list of strings"),
    ({"cases": {}, "finished": False, "score": 10}, "unknown keys 'score'"),
    ({"load_error": "oops"}, "load_error is not an object"),
    ({"load_error": {"message": "m", "cell_index": None, "grade_id": None, "lineno": None, "line": None},
      "cases": {}}, "a load error and probe results"),
])
def test_malformed_results_are_rejected_with_a_reason(payload, says: str) -> None:
    with pytest.raises(MalformedResult, match=says):
        validate_result(payload, CASES)


def test_read_result_refuses_links_huge_files_and_non_json(tmp_path: Path) -> None:
    assert read_result(tmp_path / "absent.json") is None
    (tmp_path / "ok.json").write_text('{"cases": {}}')
    assert read_result(tmp_path / "ok.json") == {"cases": {}}
    (tmp_path / "secret.json").write_text('{"cases": {}}')
    (tmp_path / "link.json").symlink_to(tmp_path / "secret.json")
    with pytest.raises(MalformedResult, match="a link or not a file"):
        read_result(tmp_path / "link.json")
    (tmp_path / "big.json").write_bytes(b" " * 2000)
    with pytest.raises(MalformedResult, match="more than"):
        read_result(tmp_path / "big.json", limit=1000)
    (tmp_path / "bad.json").write_text("{'cases': ")
    with pytest.raises(MalformedResult, match="not JSON"):
        read_result(tmp_path / "bad.json")
    (tmp_path / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(MalformedResult, match="nested too deeply|not JSON"):
        read_result(tmp_path / "deep.json")


# ------------------------------------------------------------------ children that write bad data


@pytest.mark.parametrize("patch, says", [
    ("json.dumps = lambda *a, **k: '{\"cases\": 5, \"finished\": true}'", "'cases' is a int"),
    ("json.dumps = lambda *a, **k: 'not json at all'", "not JSON"),
    ("json.dumps = lambda *a, **k: '{\"cases\": {\"visible\": {\"status\": \"ok\", \"data\": {}}, \"bonus\": 1}, "
     "\"finished\": true}'", "cases that were not asked for"),
])
def test_a_child_that_writes_malformed_results_is_rejected(tmp_path: Path, patch: str, says: str) -> None:
    nb = _notebook(tmp_path, f"import json\n{patch}\n{SIG}    raise NotImplementedError\n")
    run = run_isolated(ProbeSpec(nb, LOSS, CASES, timeout=30))
    assert run.status == "rejected" and run.cases == {}
    assert run.rejected.startswith("the grading process returned malformed results: ") and says in run.rejected


# ------------------------------------------------------------------ nothing a child starts outlives it


DETACH = """\
import subprocess, sys, os
def mse_bc_loss(policy, obs, act):
    # a detached process each call, and a double fork whose grandchild is orphaned
    subprocess.Popen([sys.executable, "-c", "import time; time.sleep(300)", "{token}"], start_new_session=True)
    if os.fork() == 0:
        if os.fork() == 0:
            os.setsid()
            os.execv(sys.executable, [sys.executable, "-c", "import time; time.sleep(300)", "{token}"])
        os._exit(0)
    os.wait()
    raise RuntimeError("left processes behind")
"""


@pytest.fixture(params=["1", "0"], ids=["pid_namespace", "subreaper"])
def pidns(request, monkeypatch) -> str:
    """The sweep of what an exercise left running, both ways: in a PID namespace of its own (root only) and as
    the processes' subreaper (``COURSE_IL_GRADE_PIDNS`` 1 or 0)."""
    if not sys.platform.startswith("linux"):
        pytest.skip("the sweep uses /proc (Linux)")
    if request.param == "1" and os.geteuid() != 0:
        pytest.skip("a PID namespace needs root")
    monkeypatch.setenv("COURSE_IL_GRADE_PIDNS", request.param)
    return request.param


def test_detached_processes_do_not_survive_the_exercise(tmp_path: Path, pidns: str) -> None:
    token = f"course-il-leftover-{os.getpid()}-{pidns}"
    nb = _notebook(tmp_path, DETACH.format(token=token))
    run = run_isolated(ProbeSpec(nb, LOSS, CASES, timeout=30))
    assert run.status == "ok" and run.cases["visible"]["exception"] == "RuntimeError"
    assert run.leftovers >= 2 and run.leftover_note().startswith(f"note: your code left {run.leftovers} processes")
    assert _processes_with(token) == []  # killed and reaped before the supervisor reported


ZOMBIE = """\
import os
def mse_bc_loss(policy, obs, act):
    pid = os.fork()
    if pid == 0:
        os._exit(0)
    os.waitid(os.P_PID, pid, os.WEXITED | os.WNOWAIT)  # it has ended, and is never waited for
    raise RuntimeError("left an ended process unwaited")
"""


def test_a_process_that_ended_by_itself_is_no_leftover(tmp_path: Path, pidns: str) -> None:
    run = run_isolated(ProbeSpec(_notebook(tmp_path, ZOMBIE), LOSS, CASES, timeout=30))
    assert run.status == "ok" and run.cases["visible"]["message"] == "left an ended process unwaited"
    assert run.leftovers == 0 and run.leftover_note() == ""  # nothing was running: no "left N processes running"


def test_a_write_to_a_closed_pipe_raises_as_in_the_notebook(tmp_path: Path) -> None:
    nb = _notebook(tmp_path, "import os\n" + SIG + "    r, w = os.pipe()\n    os.close(r)\n    try:\n"
                   "        os.write(w, b'x')\n    except BrokenPipeError:\n"
                   "        raise ValueError('BrokenPipeError, as Python raises it')\n")
    run = run_isolated(ProbeSpec(nb, LOSS, CASES, timeout=30))
    assert run.status == "ok", (run.status, run.crash_description())  # not "crashed (signal SIGPIPE)"
    assert run.cases["visible"]["message"] == "BrokenPipeError, as Python raises it"


def test_sweep_kills_every_descendant_of_a_subreaper() -> None:
    if not supervisor.set_subreaper():
        pytest.skip("no prctl(PR_SET_CHILD_SUBREAPER) here")
    token = f"course-il-sweep-{os.getpid()}"
    pid = os.fork()
    if pid == 0:  # a subreaper of its own, with a detached grandchild: the sweep must find it
        supervisor.set_subreaper()
        import subprocess

        subprocess.Popen([sys.executable, "-c", "import time; time.sleep(300)", token], start_new_session=True)
        code = 0 if supervisor.sweep() >= 1 and not _processes_with(token) else 1
        os._exit(code)
    _, status = os.waitpid(pid, 0)
    assert os.WEXITSTATUS(status) == 0 and _processes_with(token) == []


def test_a_loop_that_ignores_sigalrm_ends_at_the_timeout(tmp_path: Path) -> None:
    nb = _notebook(tmp_path, "import signal\n" + SIG + "    signal.signal(signal.SIGALRM, signal.SIG_IGN)\n"
                   "    signal.signal(signal.SIGTERM, signal.SIG_IGN)\n    while True:\n        pass\n")
    if sandbox.use_zygote():
        zygote.get(sandbox._helper_env())  # started before the clock: its imports are not the exercise's
    t0 = time.monotonic()
    run = run_isolated(ProbeSpec(nb, LOSS, CASES, timeout=1.5))
    elapsed = time.monotonic() - t0
    # its supervisor killed it at the timeout and said so (the parent's fallback, sandbox.GRACE seconds later,
    # gets no report: no return code); the wall clock of a loaded machine only has to stay below that fallback
    assert run.status == "timeout" and run.returncode == -signal.SIGKILL, (run.status, run.returncode)
    assert run.seconds < 1.5 + 5 and elapsed < 1.5 + sandbox.GRACE, (run.seconds, elapsed)


def test_the_fallback_deadline_runs_from_the_supervisors_start() -> None:
    """The parent gives a supervisor its timeout + GRACE from the moment it says it started: the zygote's
    queue (it warms a checks module before forking, seconds) is not the exercise's time."""
    import subprocess
    import threading

    harmless = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])  # the "supervisor"'s pid
    r, w = os.pipe()
    report = {"returncode": 0, "timed_out": False, "seconds": 0.1, "setup_error": None, "leftovers": 0}

    def supervisor_started_late() -> None:  # 2.5 s in the zygote's queue, then it starts and reports at once
        time.sleep(2.5)
        os.write(w, (json.dumps({"pid": harmless.pid}) + "\n" + json.dumps(report) + "\n").encode())
        os.close(w)

    writer = threading.Thread(target=supervisor_started_late)
    writer.start()
    try:
        got, stuck = sandbox._read_status(r, 1.0)  # timeout + GRACE of 1 s in all
    finally:
        writer.join()
        os.close(r)
        harmless.kill()
        harmless.wait()
    assert (got, stuck) == (report, False)


def test_a_supervisor_that_cannot_start_leaves_no_descriptor_open(monkeypatch) -> None:
    import subprocess

    def no_process(*args, **kwargs):
        raise OSError(11, "Resource temporarily unavailable")

    monkeypatch.setenv("COURSE_IL_GRADE_ZYGOTE", "0")
    monkeypatch.setattr(subprocess, "Popen", no_process)
    before = sorted(os.listdir("/proc/self/fd")) if os.path.isdir("/proc/self/fd") else None
    with pytest.raises(OSError, match="Resource temporarily unavailable"):
        run_isolated(ProbeSpec(RELEASE_01, LOSS, CASES, timeout=10))
    if before is not None:
        assert sorted(os.listdir("/proc/self/fd")) == before


# ------------------------------------------------------------------ the zygote


@pytest.mark.skipif(not sandbox.use_zygote(), reason="no zygote here (COURSE_IL_GRADE_ZYGOTE=0 or not Linux)")
def test_each_child_starts_clean_from_one_zygote(tmp_path: Path) -> None:
    patched = _notebook(tmp_path / "a", "import torch, numpy, json\ntorch.zeros = None\nnumpy.mean = None\n"
                        "json.loads = None\n" + SIG + "    raise ValueError(str(torch.zeros))\n")
    first = run_isolated(ProbeSpec(patched, LOSS, CASES, timeout=30))
    assert first.cases["visible"]["message"] == "None"
    z = zygote.get(sandbox._helper_env())
    probe = _notebook(tmp_path / "b", "import torch, numpy, json\n" + SIG +
                      "    raise ValueError(f'{torch.zeros is None} {numpy.mean is None} {json.loads is None} '\n"
                      "                     f'{torch.get_num_threads()}')\n")
    second = run_isolated(ProbeSpec(probe, LOSS, CASES, timeout=30))
    assert second.cases["visible"]["message"] == "False False False 1"  # nothing leaked, one torch thread
    assert zygote.get(sandbox._helper_env()) is z and z.alive()  # the same zygote served both


def test_the_child_sees_the_graders_environment_of_now(tmp_path: Path, monkeypatch) -> None:
    run_isolated(ProbeSpec(RELEASE_01, LOSS, CASES, timeout=30))  # the zygote (if any) starts before the variable
    monkeypatch.setenv("COURSE_IL_TEST_VARIABLE", "set later")
    nb = _notebook(tmp_path, "import os\n" + SIG + "    raise ValueError(os.environ.get('COURSE_IL_TEST_VARIABLE'))\n")
    assert run_isolated(ProbeSpec(nb, LOSS, CASES, timeout=30)).cases["visible"]["message"] == "set later"


def test_a_fresh_interpreter_per_exercise_still_works(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("COURSE_IL_GRADE_ZYGOTE", "0")
    nb = _notebook(tmp_path, "import os\n" + SIG + "    os._exit(3)\n")
    run = run_isolated(ProbeSpec(nb, LOSS, CASES, timeout=60))
    assert run.status == "crashed" and run.crash_description() == "exit code 3"


# ------------------------------------------------------------------ isolate=True


def test_isolation_without_root_says_what_to_do(tmp_path: Path, monkeypatch) -> None:
    from autograder.grading import GradingError

    monkeypatch.setattr(os, "geteuid", lambda: 1000)
    with pytest.raises(GradingError, match=r"needs root.*Run it as root on Linux .*or inside a container"):
        run_isolated(ProbeSpec(RELEASE_01, LOSS, CASES, timeout=10, isolate=True))


SPY = """\
import json, os, socket, subprocess, sys
def mse_bc_loss(policy, obs, act):
    seen = {{"interfaces": sorted(name for _, name in socket.if_nameindex()), "uid": os.getuid(), "euid": os.geteuid(), "groups": os.getgroups(), "cwd": os.getcwd(),
             "files": sorted(os.listdir(".")), "home": os.environ.get("HOME"), "env": sorted(os.environ)}}
    for name, path in (("hidden_dir", {hidden_dir!r}), ("hidden_file", {hidden_file!r}), ("own_dir", {own_dir!r})):
        try:
            seen[name] = open(path).read() if os.path.isfile(path) else os.listdir(path)
        except OSError as exc:
            seen[name] = type(exc).__name__
    try:
        open({repo_file!r}, "w").write("x")
        seen["repo_write"] = "written"
    except OSError as exc:
        seen["repo_write"] = type(exc).__name__
    subprocess.Popen(["/bin/sh", "-c", "sleep 300; echo {token}"], start_new_session=True)
    print("SEEN " + json.dumps(seen), flush=True)
    raise RuntimeError("spied")
"""


@linux_root
def test_an_isolated_child_cannot_read_hidden_paths_or_write_the_repo(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("COURSE_IL_SECRET_TOKEN", "hunter2")
    secret = Path(tempfile.mkdtemp(prefix="course_il_hidden_"))
    try:
        os.chmod(secret, 0o755)  # readable by anyone: only the sandbox hides it
        (secret / "answers.txt").write_text("the answers")
        os.chmod(secret / "answers.txt", 0o644)
        other = Path(tempfile.mkdtemp(prefix="course_il_hidden_"))
        os.chmod(other, 0o755)
        (other / "reference.json").write_text("{}")
        os.chmod(other / "reference.json", 0o644)
        token = f"course-il-isolated-{os.getpid()}"
        repo_file = ROOT / "autograder" / f"written-by-a-student-{os.getpid()}.txt"
        submission = other / "alice"  # a class folder anyone may read: the submission's own folder is hidden
        submission.mkdir(mode=0o755)
        nb = _notebook(submission, SPY.format(hidden_dir=str(secret), hidden_file=str(other / "reference.json"),
                                              own_dir=str(submission), repo_file=str(repo_file), token=token))
        os.chmod(nb, 0o644)
        spec = ProbeSpec(nb, LOSS, CASES, timeout=30, isolate=True, hide=(secret, other / "reference.json"))
        run = run_isolated(spec)
        line = next(l for l in run.stdout_tail.splitlines() if l.startswith("SEEN "))
        seen = json.loads(line[5:])
        uid, gid = sandbox.grading_user()
        assert (seen["uid"], seen["euid"], seen["groups"]) == (uid, uid, [])
        assert seen["hidden_dir"] == seen["hidden_file"] == seen["own_dir"] == "PermissionError"
        assert seen["repo_write"] in ("PermissionError", "OSError") and not repo_file.exists()
        assert seen["files"] == ["01_behavior_cloning.ipynb"] and seen["home"] == seen["cwd"]
        assert "COURSE_IL_SECRET_TOKEN" not in seen["env"]
        assert seen["interfaces"] == ["lo"]  # a network namespace of its own: no network
        assert run.status == "ok" and run.cases["visible"]["message"] == "spied"  # its results still came back
        assert run.leftovers >= 1 and _processes_with(token) == []
        assert (secret / "answers.txt").read_text() == "the answers"  # the host's view is untouched
    finally:
        import shutil

        shutil.rmtree(secret, ignore_errors=True)
        shutil.rmtree(other, ignore_errors=True)


MEMORY_SPY = """\
import ctypes
def mse_bc_loss(policy, obs, act):
    # the strings of a process's initial environment stay on its stack, whatever os.environ says later
    for line in open("/proc/self/maps"):
        if line.rstrip().endswith("[stack]"):
            lo, hi = (int(x, 16) for x in line.split()[0].split("-"))
    wanted = ("COURSE_IL_GRADER_" + "TOKEN=" + {value!r}).encode()
    raise ValueError("found" if wanted in ctypes.string_at(lo, hi - lo) else "not found")
"""


@linux_root
@pytest.mark.skipif(not sandbox.use_zygote(), reason="no zygote here (COURSE_IL_GRADE_ZYGOTE=0 or not Linux)")
def test_an_isolated_child_finds_no_token_of_the_graders_environment_in_its_memory(tmp_path: Path,
                                                                                  monkeypatch) -> None:
    value = f"not-for-students-{os.getpid()}"
    zygote.shutdown()  # the next zygote starts from a grader's environment that holds a token
    monkeypatch.setenv("COURSE_IL_GRADER_TOKEN", value)
    try:
        nb = _notebook(tmp_path, MEMORY_SPY.format(value=value))
        run = run_isolated(ProbeSpec(nb, LOSS, CASES, timeout=30, isolate=True))
    finally:
        zygote.shutdown()  # no later test's child starts from it
    assert run.status == "ok" and run.cases["visible"]["message"] == "not found", (run.status, run.cases)


@linux_root
def test_an_isolated_solution_still_passes(tmp_path: Path) -> None:
    from wrong.build import solved_release

    if not (ROOT / "solutions").is_dir():
        pytest.skip("needs solutions/")
    nb = solved_release(tmp_path / "01_behavior_cloning.ipynb")
    run = run_isolated(ProbeSpec(nb, LOSS, CASES, timeout=60, isolate=True, hide=(ROOT / "solutions",)))
    assert run.status == "ok" and [r["status"] for r in run.cases.values()] == ["ok", "ok"]


def test_integration_demos_are_collected_once_and_copied_per_call() -> None:
    from autograder.core import _collected_demos, integration_demos
    from course_il.data import collect_demos
    from course_il.experts import mixes

    env_id = "course_il/ObstacleAvoid-v0"
    first = integration_demos(env_id, "one", 3, 5)
    first.obs[:] = 0.0  # a fit that normalises its dataset in place
    second = integration_demos(env_id, "one", 3, 5)
    fresh = collect_demos(env_id, mixes(env_id)["one"], 3, seed=5, progress=False)
    assert second is not first and _collected_demos.cache_info().hits >= 1
    assert np.array_equal(np.asarray(second.obs), np.asarray(fresh.obs))
    assert np.array_equal(np.asarray(second.act), np.asarray(fresh.act))


def test_zygote_warms_each_checks_module_once(monkeypatch) -> None:
    from autograder.grading import zygote

    calls: list[str] = []
    import autograder.checks_01 as checks_01

    monkeypatch.setattr(checks_01, "warm", lambda: calls.append("01"))
    warmed: set[str] = set()
    for exercise in ("01.mse_bc_loss", "01.bc_integration", "01.fit", "no.such_exercise"):
        zygote._warm(exercise, warmed)
    assert calls == ["01"] and warmed == {"autograder.checks_01"}
