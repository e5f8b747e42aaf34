"""Reference outputs of the instructor's grading path: the probes run on the solution notebooks, salted.

``course-il grade --reference solutions/`` does not compare with the expected
data shipped in the package (a submission can read or replay them): it draws a
probe salt (``autograder.core.set_probe_salt``) the submission cannot know
before it runs, and computes the reference outputs for that salt here, from the
solution notebooks::

    ref = reference_outputs("solutions", "01_behavior_cloning", salt=123, checks=["mse_bc_loss"])
    ref["mse_bc_loss"]["visible"]        # the solution's probe data, as autograder/expected holds them

Each computation runs in a fresh interpreter (``python -m
autograder.grading.reference``) that loads the solution notebook with
``course_il.exercises.load`` and runs the probes: no student code ever runs in
it, and it runs before any student child of the notebook. The outputs go, as
JSON rounded like the stored expected data, to a private folder
(``reference_dir()``, mode 0700) that the grader hides from the student
children, and are cached there and in memory per (solution notebook, salt,
check) for a batch. Worker processes of a batch share the folder named by the
environment variable ``COURSE_IL_REFERENCE_DIR`` (``share_reference_dir()`` sets
it), so each (notebook, salt, check) is computed about once per batch.

**Salts and thresholds.** A salt changes every input of the unit checks
(``probe_seed``); their judges compare with the reference outputs of the same
salt or rebuild the case from its salted seed. Judges whose thresholds were set
on the stored seeds:

* the statistical tests, ``02.gmm_sample`` (z-tests, ``ALPHA = 1e-4`` per case)
  and ``03.ar_sample`` (chi-square tests, ``ALPHA_TOTAL = 1e-3`` per case): under
  a salt the reference's own draws are fresh too, so a correct sampler, the
  solution included, is rejected with at most that documented probability per
  case (measured on the solutions: no rejection in 300 salts x 2 cases);
* ``03.ar_sample`` also asks for the argmax at temperature 1e-3, which a known
  joint model drawn afresh can defeat with nearly tied logits (12 false
  rejections in 600 cases when the model was salted): the known joint models
  (``joint_tables``) keep their stored seeds, the generators, global seeds and
  the log-prob cases' order are salted;
* ``04.ddpm_sample`` / ``04.ddim_sample`` estimate the mixture's weights from
  the samples with tolerances set on the stored generator seeds (1 false
  rejection in 600 cases each with fresh ones): the samplers' generator seeds
  stay the stored ones, their inputs (``obs``) are salted, so stored samples
  still fail (0 false rejections in 600 cases);
* the integration checks train a policy on a budget calibrated on the stored
  training seeds (data, initialisation, minibatches), which stay the stored
  ones in every path: with fresh training seeds notebook 02's mixture collapsed
  (5 % success at salts 1 and 7, against a threshold of 70 %). ``01``, ``03`` and
  ``06`` evaluate on salted episodes (the solutions: 100 %, 119 of 120, 100 of 100
  episodes over 3-6 salts, against 80 %, 80 % and 90 %: false rejections below
  1e-6 per grading); ``02`` and ``04`` keep the stored episodes, whose thresholds
  leave too little room for fresh ones (fresh episodes gave 02 80-100 %, 127 of
  140, against 70 %, and 04 50-80 %, 68 of 100, against 40 %: 0.15 % and 0.25 %
  false rejections per grading, where the stored episodes pass every time).

**What a salt does not stop.** The probe still runs in the student's process,
so its data can be forged. Checks judged against reference outputs (most unit
checks) or against closed forms rebuilt from the salted seeds reject forged data
unless the forger computed the right answers, which is the work. Checks judged by
properties of the child's data alone, the integration checks (a success rate
against a threshold) and ``06.dagger`` / ``06.hg_dagger`` (the event log of the
check's world), accept data forged to have those properties. Probes without
random inputs (``04.cosine_beta_schedule``: a schedule for fixed T) give the
same data under every salt, so a copy of the stored data passes them; so do
tables precomputed for the stored known joint models of notebook 03.
"""

from __future__ import annotations

import atexit
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

REFERENCE_TIMEOUT = 1200.0
"""wall-clock seconds for the reference outputs of one notebook (its integration checks train policies)"""

REFERENCE_DIR_ENV = "COURSE_IL_REFERENCE_DIR"

_CACHE: dict[tuple[str, str, int, str], dict[str, Any]] = {}
_DIR: Path | None = None


class ReferenceUnavailable(RuntimeError):
    """The reference outputs cannot be computed (no such solution notebook, or it fails its own probes):
    a fault of the grader's setup, the same for every submission."""


def reference_dir() -> Path:
    """The private folder of the reference outputs: ``$COURSE_IL_REFERENCE_DIR`` when a batch shares
    one, else this process's own (created on first use, mode 0700, removed at exit)."""
    global _DIR
    shared = os.environ.get(REFERENCE_DIR_ENV)
    if shared and Path(shared).is_dir():
        return Path(shared)
    if _DIR is None or not _DIR.is_dir():
        _DIR = Path(tempfile.mkdtemp(prefix="course_il_reference_"))
        os.chmod(_DIR, 0o700)
        atexit.register(shutil.rmtree, _DIR, True)
    return _DIR


def share_reference_dir() -> Path:
    """Make this process's reference folder the one its worker processes use (``$COURSE_IL_REFERENCE_DIR``)."""
    path = reference_dir()
    os.environ[REFERENCE_DIR_ENV] = str(path)
    return path


def _cache_file(notebook: str, digest: str, salt: int, check: str) -> Path:
    return reference_dir() / f"{notebook}.{digest}.{salt}.{check}.json"


def solution_notebook(solutions: str | Path, notebook: str) -> Path:
    """``solutions/<notebook>.ipynb``; ``ReferenceUnavailable`` when the folder does not hold it."""
    path = Path(solutions).resolve() / f"{notebook}.ipynb"
    if not path.is_file():
        raise ReferenceUnavailable(f"the reference folder {Path(solutions)} has no {notebook}.ipynb: give the "
                                   "solutions folder of the course (course-il grade --reference solutions/ ...)")
    return path


def reference_outputs(
    solutions: str | Path,
    notebook: str,
    salt: int,
    checks: Iterable[str] | None = None,
    timeout: float = REFERENCE_TIMEOUT,
) -> dict[str, dict[str, Any]]:
    """``{check: {case: data}}``: the probe data of the solution notebook's functions for ``salt``.

    ``checks`` names the checks wanted (default: every check of the notebook's
    exercises); those already computed for this solution notebook and salt come
    from the cache, the others from one fresh interpreter. Raises
    ``ReferenceUnavailable`` when the solution notebook is missing or a probe
    fails on it.
    """
    from autograder import contract
    from autograder.grading.sandbox import child_env
    from autograder.grading.supervisor import die_with_parent

    path = solution_notebook(solutions, notebook)
    known = {ex.check for ex in contract.exercises(notebook)}
    wanted = sorted(known if checks is None else set(checks))
    unknown = sorted(set(wanted) - known)
    if unknown:
        raise KeyError(f"notebook {notebook} has no checks {', '.join(unknown)}")
    digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    for c in wanted:  # computed by this process before, or by another worker of the batch
        file = _cache_file(notebook, digest, salt, c)
        if (digest, notebook, salt, c) not in _CACHE and file.is_file():
            _CACHE[(digest, notebook, salt, c)] = json.loads(file.read_text(encoding="utf-8"))
    missing = [c for c in wanted if (digest, notebook, salt, c) not in _CACHE]
    if missing:
        out = reference_dir() / f"{notebook}.{digest}.{salt}.computed.{os.getpid()}.json"
        cmd = [sys.executable, "-m", "autograder.grading.reference", str(path), notebook, str(int(salt)), str(out),
               *missing]
        try:
            # the environment of a grading child: the reference computes what a correct submission computes
            proc = subprocess.run(cmd, env=child_env(), stdin=subprocess.DEVNULL, capture_output=True, text=True,
                                  timeout=timeout, cwd=str(reference_dir()),
                                  # a killed grader leaves no reference process behind (Linux)
                                  preexec_fn=(lambda: die_with_parent(9)) if sys.platform.startswith("linux") else None)
        except subprocess.TimeoutExpired:
            raise ReferenceUnavailable(f"the reference outputs of {notebook} (salt {salt}) took more than "
                                       f"{timeout:g} s") from None
        if proc.returncode != 0 or not out.is_file():
            raise ReferenceUnavailable(f"the solution notebook {path} failed its own probes (salt {salt}, exit "
                                       f"code {proc.returncode}):\n{(proc.stderr or proc.stdout)[-3000:]}")
        computed = json.loads(out.read_text(encoding="utf-8"))["checks"]
        out.unlink()
        for name in missing:
            _CACHE[(digest, notebook, salt, name)] = computed[name]
            file = _cache_file(notebook, digest, salt, name)
            tmp = file.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text(json.dumps(computed[name], allow_nan=True), encoding="utf-8")
            os.replace(tmp, file)  # atomic: another worker reads all of it or nothing
    return {c: _CACHE[(digest, notebook, salt, c)] for c in wanted}


# ------------------------------------------------------------------ the reference process


def compute(solution: Path, notebook: str, salt: int, checks: list[str]) -> dict[str, dict[str, Any]]:
    """In this process: the probe data of ``checks`` on the functions of ``solution`` under ``salt``,
    rounded as the stored expected data are (``autograder.core.round_floats``)."""
    import torch

    from autograder import contract
    from autograder.core import plain, round_floats, set_probe_salt
    from course_il.exercises import load

    torch.set_num_threads(1)
    set_probe_salt(salt)
    by_name = {ex.check: ex.get_check() for ex in contract.exercises(notebook)}
    out: dict[str, dict[str, Any]] = {}
    for name in checks:
        check = by_name[name]
        fns = load(solution, check.functions)
        out[name] = {case: round_floats(plain(check.probe(*(fns[n] for n in check.functions), hidden=case == "hidden")))
                     for case in check.cases}
    return out


def main(argv: list[str]) -> int:
    solution, notebook, salt, out = Path(argv[1]), argv[2], int(argv[3]), Path(argv[4])
    import warnings

    warnings.filterwarnings("ignore")
    t0 = time.perf_counter()
    checks = compute(solution, notebook, salt, argv[5:])
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps({"notebook": notebook, "salt": salt, "seconds": time.perf_counter() - t0,
                               "checks": checks}, allow_nan=True), encoding="utf-8")
    os.replace(tmp, out)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
