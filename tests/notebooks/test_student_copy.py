"""A student's copy of the repository (everything but ``solutions/``) works on its own.

The README lets an instructor hand out the repository without ``solutions/``.
In such a copy the tests that need the reference notebooks skip, saying so
(``requires_solutions`` in ``tests/conftest.py``), the others pass, and
``course-il reproduce`` (``make demo``) runs the experiments on ``notebooks/``,
the student's own code, and says that it does. This builds such a copy from the
files git tracks and runs a representative subset of the tests and the demo in
it (kept small: the whole suite runs in the instructor's copy anyway).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# fast, and between them they touch the loader, the grader, its CLI and the release
SUBSET = ["tests/kit/test_exercises.py", "tests/grading/test_grading.py", "tests/kit/test_cli.py"]


def _tracked_files() -> list[str]:
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True, timeout=60).stdout
        files = [f for f in out.decode().split("\0") if f]
    except (OSError, subprocess.SubprocessError):
        skip = {".git", ".venv", "results", "build", "__pycache__", ".pytest_cache"}
        files = [str(p.relative_to(ROOT)) for p in ROOT.rglob("*")
                 if p.is_file() and not skip & set(p.relative_to(ROOT).parts)]
    return [f for f in files if (ROOT / f).is_file()]


def student_copy(dest: Path) -> Path:
    """The repository at ``dest`` without ``solutions/``."""
    for rel in _tracked_files():
        if rel.split("/")[0] == "solutions":
            continue
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, target)
    return dest


def _run(args: list[str], cwd: Path, timeout: float) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    # the copy's own packages, not the instructor's checkout the test runs from
    env.update(PYTHONPATH=str(cwd), COURSE_IL_FAST="1", MPLBACKEND="Agg", OMP_NUM_THREADS="1",
               OMP_WAIT_POLICY="PASSIVE", PYTHONDONTWRITEBYTECODE="1")
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


@pytest.mark.slow
def test_a_copy_without_solutions_passes_its_tests_and_runs_the_demo(tmp_path: Path) -> None:
    copy = student_copy(tmp_path / "course_il")
    assert not (copy / "solutions").exists() and (copy / "notebooks" / "01_behavior_cloning.ipynb").exists()
    probe = _run(["-c", "import course_il; print(course_il.__file__)"], copy, 60)
    assert probe.stdout.strip().startswith(str(copy)), probe.stdout + probe.stderr  # the copy's own kit

    tests = _run(["-m", "pytest", "-q", "-x", "-rs", "-p", "no:cacheprovider", "-m", "not slow", *SUBSET], copy, 600)
    out = tests.stdout + tests.stderr
    assert tests.returncode == 0, out[-3000:]
    assert " passed" in out and "skipped" in out
    assert "needs solutions/" in out and "FileNotFoundError" not in out  # skipped, saying why

    experiments = _run(["-m", "course_il", "reproduce", "--list"], copy, 120)
    assert experiments.returncode == 0, experiments.stderr
    bc = next(line.split()[0] for line in experiments.stdout.splitlines() if "C1" in line.split()[1:] or " C1," in line)
    demo = _run(["-m", "course_il", "reproduce", "--fast", "--no-tour", "--only", bc, "--out", str(tmp_path / "results")],
                copy, 600)
    said = demo.stdout + demo.stderr
    assert demo.returncode == 0, said[-3000:]
    assert "notebooks" in said, said[-3000:]  # it says it runs the student's own notebooks/
