"""The expected data and the judges hold on another CPU.

Another CPU (AVX-512, AVX2, Apple's NEON), BLAS or thread count sums float32 numbers in another order,
and the solutions' probe data then differ in their last bits. ``course-il assign --check`` must still
call the committed data up to date, and the solutions must keep every point. The tests below make
another reduction order on this machine by switching torch's vectorised kernels off
(``ATEN_CPU_CAPABILITY=default``) and using two threads, then regenerate the expected data.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from autograder.core import EXPECTED_DIR
from autograder.grading import release
from wrong.build import ROOT

# Run in a child: ATEN_CPU_CAPABILITY is read once, when torch loads. It regenerates the expected data
# into argv[1], then judges that probe data (the solutions' answers, computed in another order) against
# the committed expected data, as the grader would, and prints the checks that failed as JSON.
REGENERATE_AND_JUDGE = r"""
import json, sys
from pathlib import Path
import torch
from autograder import contract
from autograder.core import load_expected
from autograder.grading.release import compute_expected

torch.set_num_threads = lambda n: None  # compute_expected asks for one thread; keep the two set below
compute_expected(sys.argv[2], sys.argv[1])
failed = []
for stem in contract.NOTEBOOKS:
    fresh = json.loads((Path(sys.argv[1]) / f"{stem}.json").read_text())["checks"]
    committed = load_expected(stem)
    for name, cases in fresh.items():
        check = next(ex.get_check() for ex in contract.exercises(stem) if ex.get_check().name == name)
        for case, data in cases.items():
            try:
                check.judge(data, committed[name][case], case == "hidden")
            except AssertionError as exc:
                failed.append(f"{stem} {name} {case}: {str(exc).splitlines()[0]}")
print(json.dumps({"failed": failed, "threads": torch.get_num_threads()}))
"""


@pytest.fixture(scope="module")
def other_order(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    if not (ROOT / "solutions").is_dir():
        pytest.skip("needs solutions/ (the instructor's copy)")
    out = tmp_path_factory.mktemp("expected_other_order")
    env = {**os.environ, "ATEN_CPU_CAPABILITY": "default", "OMP_NUM_THREADS": "2", "MKL_NUM_THREADS": "2",
           "OMP_WAIT_POLICY": "PASSIVE"}
    proc = subprocess.run([sys.executable, "-c", REGENERATE_AND_JUDGE, str(out), str(ROOT / "solutions")],
                          env=env, capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out, json.loads(proc.stdout.strip().splitlines()[-1])


def _trees(out: Path) -> tuple[dict[str, Path], dict[str, Path]]:
    fresh = {p.name: p for p in sorted(out.glob("*.json"))}
    committed = {p.name: p for p in sorted(EXPECTED_DIR.glob("*.json"))}
    assert fresh.keys() == committed.keys() and fresh
    return fresh, committed


@pytest.mark.slow
def test_check_passes_with_another_reduction_order_and_fails_at_a_tolerance_too_tight(other_order) -> None:
    out, _ = other_order
    fresh, committed = _trees(out)
    changed = [name for name in fresh if fresh[name].read_bytes() != committed[name].read_bytes()]
    assert changed, "another reduction order changed no number: this test would prove nothing"
    assert release.compare_trees(fresh, committed) == []
    # the same data at one float32 step, or at the fixed 1e-5 relative tolerance of before: stale, wrongly
    too_tight = release.compare_trees(fresh, committed, ulps=1)
    assert too_tight and all("expected data differ" in p and "float32 steps" in p for p in too_tight), too_tight


@pytest.mark.slow
def test_the_solutions_keep_every_point_when_computed_in_another_order(other_order) -> None:
    _, report = other_order
    assert report["threads"] == 2
    assert report["failed"] == []


def test_tolerance_follows_each_arrays_scale() -> None:
    eps = release.FLOAT32_EPS
    # a gradient array whose small entries moved by a step of its largest one: the same result
    grads = {"g": [2.0, 2e-4, -1e-6]}
    assert release.first_difference({"g": [2.0, 2e-4 + 100 * eps * 2.0, -1e-6]}, grads) is None
    # the same move, alone in its own array, is 10^4 of its own steps: a difference
    where = release.first_difference({"g": [2e-4 + 100 * eps * 2.0]}, {"g": [2e-4]})
    assert where is not None and where.startswith("/g[0]:") and "float32 steps" in where
    # a scalar has its own scale; a zero takes its record's
    assert release.first_difference({"v": 16.8 + 1e-5, "w": 0.0}, {"v": 16.8, "w": 0.0}) is None
    assert release.first_difference({"v": 1.0, "w": 1e-5}, {"v": 1.0, "w": 0.0}) is None
    assert release.first_difference({"v": 1.0, "w": 1e-3}, {"v": 1.0, "w": 0.0}) is not None
    # exact parts stay exact
    assert release.first_difference({"n": 3}, {"n": 4}) == "/n: 3 against 4"
    assert release.first_difference({"s": "a"}, {"s": "b"}) == "/s: 'a' against 'b'"
    assert release.first_difference({"x": [1.0, 2.0]}, {"x": [1.0]}) == "/x: 2 entries against 1"
    assert "on one side only" in release.first_difference({"x": 1.0}, {"y": 1.0})
    assert release.first_difference({"x": float("nan")}, {"x": float("nan")}) is None
    assert release.first_difference({"x": float("nan")}, {"x": 1.0}) is not None
    assert release.first_difference({"b": True}, {"b": 1}) is not None
    # records inside lists keep their own scales
    rows = [{"a": 1000.0}, {"a": 1e-3}]
    assert release.first_difference([{"a": 1000.0}, {"a": 1e-3 + 1e-6}], rows) is not None
