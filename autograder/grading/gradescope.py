"""Gradescope: the autograder bundle of one assignment, and the ``run_autograder`` it runs per submission.

``write_bundle("01_behavior_cloning", "bundle.zip")`` writes the zip that an
instructor uploads as the assignment's autograder (``course-il
gradescope-bundle``). Gradescope unpacks it into ``/autograder/source``, runs
``setup.sh`` once as root when it builds the image, then ``run_autograder`` as
root for every submission, which must leave ``/autograder/results/results.json``
(https://gradescope-autograders.readthedocs.io/en/latest/specs/). The zip holds::

    setup.sh                  torch first (TORCH_SPEC, TORCH_INDEX), then the kit's wheel, into /autograder/venv;
                              the reference moved to /autograder/reference (root only, mode 700)
    run_autograder            python -m autograder.grading.gradescope run ...: the submission's one notebook graded
                              by `course-il grade --reference /autograder/reference --json ...`
    course_il-*.whl           the kit (no solutions inside)
    reference/NN_name.ipynb   the solution notebook, until setup.sh moves it

``run_autograder`` never leaves Gradescope without a results.json: no notebook,
several notebooks, another assignment's notebook, a grader that fails or runs
out of time each give a 0-point results.json that says what happened. Every
path is below ``AUTOGRADER_ROOT`` (default ``/autograder``) and the venv is
``AUTOGRADER_VENV`` (default ``$AUTOGRADER_ROOT/venv``), so a test can run the
bundle in a temporary folder against an existing venv.

Time: Gradescope stops a run at 10 minutes. Each exercise keeps its own timeout
(``Exercise.timeout``) when the sum of them, the reference outputs and start-up
(``worst_case_seconds``: every exercise timing out) fits ``RUN_BUDGET_SECONDS``;
otherwise ``bundle_timeouts`` lowers them in proportion, never below
``GRADESCOPE_FLOOR`` times what a correct solution was measured to take
(``Exercise.measured``), and ``run_autograder`` says in its header what was chosen.
``run_autograder`` also stops the grading at ``RUN_BUDGET_SECONDS`` and reports it,
so a submission never reaches Gradescope's limit.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import zipfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

GRADESCOPE_LIMIT_SECONDS = 600.0  # Gradescope ends a run after 10 minutes
RUN_BUDGET_SECONDS = 540.0  # run_autograder stops the grading here and still writes its results.json
REFERENCE_ALLOWANCE_SECONDS = 150.0
"""the reference outputs of one notebook (the solution's probes, in a fresh interpreter). Measured on a shared
two-core machine: 3-12 s for notebooks 01-03 and 05-07; 04 (its integration check trains) 71 s at load 5, 41 s at
load 4.5, once 127 s"""
STARTUP_SECONDS = 30.0
"""Python and the zygote starting, each checks module's warm() (its integration demonstrations): 2-9 s at load 3"""
EXERCISE_BUDGET_SECONDS = RUN_BUDGET_SECONDS - REFERENCE_ALLOWANCE_SECONDS - STARTUP_SECONDS  # 360 s for the exercises
DEFAULT_TORCH_SPEC = "torch==2.13.0"  # as the Makefile's TORCH_SPEC
DEFAULT_TORCH_INDEX = "https://download.pytorch.org/whl/cpu"  # Gradescope has no GPU: the CPU build
ROOT = Path(__file__).resolve().parents[2]  # the checkout (pyproject.toml, solutions/) when there is one


class BundleError(Exception):
    """The bundle cannot be written (unknown assignment, no solution notebook, no way to build the wheel)."""


# ------------------------------------------------------------------ the bundle


@dataclass
class Bundle:
    """A written bundle: ``timeouts`` per exercise id (``timeout`` is the largest), ``worst_case_seconds``
    of a run whose every exercise times out, and ``note``: how the timeouts were chosen."""

    path: Path
    notebook: str
    exercises: int
    timeout: float
    worst_case_seconds: float
    wheel: str
    timeouts: dict[str, float] = field(default_factory=dict)
    note: str = ""


def assignment_of(name: str | Path) -> str:
    """The contract notebook of ``name``: ``01_behavior_cloning``, ``01_behavior_cloning.ipynb``, ``01``, or a
    notebook file of that assignment (``notebooks/01_behavior_cloning.ipynb``, identified as ``course-il grade``
    does)."""
    from autograder import contract
    from autograder.grading.runner import GradingError, identify

    text = str(name)
    if Path(text).is_file():
        try:
            return identify(text)
        except GradingError as exc:
            raise BundleError(str(exc)) from None
    stem = Path(text).name.removesuffix(".ipynb")
    named = [nb for nb in contract.NOTEBOOKS if stem in (nb, nb.split("_")[0])]  # its name, or its number
    if len(named) == 1:
        return named[0]
    raise BundleError(f"no assignment {text!r}: give one of {', '.join(contract.NOTEBOOKS)} "
                      "(or its number, or a release notebook file)")


def worst_case_seconds(timeouts: Iterable[float] | Mapping[str, float]) -> float:
    """A run's bound when every exercise times out: the sum of their timeouts, the reference outputs,
    start-up."""
    values = timeouts.values() if isinstance(timeouts, Mapping) else timeouts
    return float(sum(values)) + REFERENCE_ALLOWANCE_SECONDS + STARTUP_SECONDS


def fit_timeouts(own: Mapping[str, float], floors: Mapping[str, float],
                 budget: float = EXERCISE_BUDGET_SECONDS) -> tuple[dict[str, float], list[str]]:
    """``own`` unchanged when its sum fits ``budget``; else each lowered by one factor, in whole seconds, and
    those the factor would take below their floor held at it (the factor found again for the rest). Returns
    the timeouts and the keys held at their floor; ``BundleError`` when the floors alone do not fit."""
    if sum(own.values()) <= budget:
        return {k: float(v) for k, v in own.items()}, []
    low = {k: float(math.ceil(floors[k])) for k in own}
    if sum(low.values()) > budget:
        raise BundleError(f"even at their floors the time limits take {sum(low.values()):.0f} s, beyond the "
                          f"{budget:.0f} s the exercises may use")
    held: dict[str, float] = {}
    while True:
        free = [k for k in own if k not in held]
        factor = (budget - sum(held.values())) / sum(own[k] for k in free)
        below = [k for k in free if math.floor(own[k] * factor) < low[k]]
        if not below:
            scaled = {**held, **{k: float(math.floor(own[k] * factor)) for k in free}}
            return {k: scaled[k] for k in own}, [k for k in own if k in held]
        held.update({k: low[k] for k in below})


def bundle_timeouts(notebook: str, timeout: float | None = None) -> tuple[dict[str, float], str]:
    """The timeout of each exercise of ``notebook`` in its bundle, and a sentence that says how they were chosen.

    ``timeout`` given: that for every exercise (``BundleError`` if a run could then pass the budget).
    Otherwise each exercise's own (``Exercise.timeout``), lowered in proportion when their sum does not fit
    ``EXERCISE_BUDGET_SECONDS`` (``fit_timeouts``), never below ``GRADESCOPE_FLOOR`` times its ``measured``.
    """
    from autograder import contract

    group = contract.exercises(notebook)
    if timeout is not None:
        if not timeout > 0:
            raise BundleError(f"the timeout must be > 0 seconds, got {timeout:g}")
        timeouts = {ex.id: float(timeout) for ex in group}
        worst = worst_case_seconds(timeouts)
        if worst > RUN_BUDGET_SECONDS:
            raise BundleError(f"{len(group)} exercises x {timeout:g} s could take {worst:.0f} s, beyond the "
                              f"{RUN_BUDGET_SECONDS:.0f} s a run may use (Gradescope stops at "
                              f"{GRADESCOPE_LIMIT_SECONDS:.0f} s): give --timeout "
                              f"{EXERCISE_BUDGET_SECONDS // len(group):g} or less, or none for each exercise's own")
        return timeouts, f"--timeout {timeout:g}, for every exercise"
    own = {ex.id: float(ex.timeout) for ex in group}
    floors = {ex.id: contract.GRADESCOPE_FLOOR * ex.measured for ex in group}
    try:
        timeouts, held = fit_timeouts(own, floors)
    except BundleError as exc:
        raise BundleError(f"{notebook} does not fit Gradescope's time: {exc} (the floor of an exercise is "
                          f"{contract.GRADESCOPE_FLOOR:g} x the time a correct solution was measured to take)") from None
    if timeouts == own:
        return timeouts, "each exercise's own timeout (course-il grade --list)"
    share = sum(timeouts[k] for k in own if k not in held) / sum(own[k] for k in own if k not in held)
    measured = {ex.id: ex.measured for ex in group}
    return timeouts, (f"each exercise's own timeout (course-il grade --list) lowered to {share:.0%} of it, so that "
                      f"every exercise timing out still fits {RUN_BUDGET_SECONDS:.0f} s"
                      + "".join(f"; {k} held at {timeouts[k]:g} s, {contract.GRADESCOPE_FLOOR:g} x the "
                                f"{measured[k]:g} s a correct solution took" for k in held))


def time_comment(notebook: str, timeouts: Mapping[str, float], note: str) -> str:
    """The bundle scripts' comment on time: each exercise's timeout, how they were chosen, the worst case."""
    import textwrap

    text = (f"Time: {notebook} has {len(timeouts)} exercises, with these time limits (s): "
            + ", ".join(f"{ex} {seconds:g}" for ex, seconds in timeouts.items())
            + f". Chosen: {note}. Worst case (every exercise at its limit, {REFERENCE_ALLOWANCE_SECONDS:.0f} s for "
            f"the reference outputs, {STARTUP_SECONDS:.0f} s start-up): about {worst_case_seconds(timeouts):.0f} s; "
            f"run_autograder stops the grading at {RUN_BUDGET_SECONDS:.0f} s and reports it, Gradescope stops a run at "
            f"{GRADESCOPE_LIMIT_SECONDS:.0f} s.")
    return "\n".join("# " + line for line in textwrap.wrap(text, 110, break_on_hyphens=False))


def build_wheel(dest: Path, source: Path = ROOT) -> Path:
    """The kit's wheel, built offline (``pip wheel --no-deps --no-build-isolation``) from a clean copy of
    the sources, so that neither a stale ``build/`` folder nor anything but the packages gets in."""
    if not (source / "pyproject.toml").is_file():
        raise BundleError(f"cannot build the kit's wheel: {source} is not a checkout of it (no pyproject.toml); "
                          "give --wheel course_il-*.whl")
    with tempfile.TemporaryDirectory(prefix="course_il_wheel_") as tmp:
        tree = Path(tmp) / "src"
        ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".ipynb_checkpoints")
        tree.mkdir()
        for name in ("pyproject.toml", "README.md", "LICENSE", "setup.cfg", "setup.py", "MANIFEST.in"):
            if (source / name).is_file():
                shutil.copy2(source / name, tree / name)
        for package in ("course_il", "autograder"):
            shutil.copytree(source / package, tree / package, ignore=ignore)
        out = Path(tmp) / "dist"
        proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                               "--quiet", "--wheel-dir", str(out), str(tree)],
                              capture_output=True, text=True, env={**os.environ, "PIP_DISABLE_PIP_VERSION_CHECK": "1"})
        wheels = sorted(out.glob("course_il-*.whl")) if out.is_dir() else []
        if proc.returncode != 0 or not wheels:
            raise BundleError(f"pip wheel failed ({proc.returncode}): {(proc.stderr or proc.stdout).strip()[-1500:]}")
        dest.mkdir(parents=True, exist_ok=True)
        return Path(shutil.copy2(wheels[0], dest / wheels[0].name))


SETUP_SH = """\
#!/usr/bin/env bash
# Gradescope runs this once, as root, when it builds the autograder image (this zip is in /autograder/source).
# torch first (the CPU build: Gradescope has no GPU), then the kit from its wheel, into one venv that every user can
# run; then the reference (the solution notebook) goes where only root can read it.
#   TORCH_SPEC   pip requirement for torch (default {torch_spec}, as the kit's Makefile)
#   TORCH_INDEX  pip index for torch (default {torch_index}; empty: PyPI)
{time_comment}
set -euo pipefail
ROOT="${{AUTOGRADER_ROOT:-/autograder}}"
SOURCE="$ROOT/source"
VENV="${{AUTOGRADER_VENV:-$ROOT/venv}}"
TORCH_SPEC="${{TORCH_SPEC:-{torch_spec}}}"
TORCH_INDEX="${{TORCH_INDEX-{torch_index}}}"
PYTHON="${{PYTHON:-python3}}"
export PIP_DISABLE_PIP_VERSION_CHECK=1

if [ -z "${{AUTOGRADER_SKIP_INSTALL:-}}" ]; then  # (tests set it, with AUTOGRADER_VENV an existing venv of the kit)
    if ! "$PYTHON" -c "import ensurepip, venv" 2>/dev/null; then
        apt-get install -y python3-venv python3-pip
    fi
    "$PYTHON" -m venv "$VENV"
    "$VENV/bin/python" -m pip install --quiet ${{TORCH_INDEX:+--index-url "$TORCH_INDEX"}} "$TORCH_SPEC"
    "$VENV/bin/python" -m pip install --quiet "$SOURCE"/{wheel}
    chmod -R a+rX "$VENV"  # the students' code runs as another user, with this Python
fi
"$VENV/bin/python" -c "import torch, course_il, autograder.grading.gradescope"

install -d -m 700 "$ROOT/reference"
cp "$SOURCE"/reference/*.ipynb "$ROOT/reference/"
chmod 600 "$ROOT/reference"/*.ipynb
rm -rf "$SOURCE/reference"
chmod 700 "$SOURCE"
echo "course_il autograder for {notebook} installed in $VENV"
"""

RUN_AUTOGRADER = """\
#!/usr/bin/env bash
# Gradescope runs this as root, in /autograder, for every submission; it writes results/results.json.
{time_comment}
ROOT="${{AUTOGRADER_ROOT:-/autograder}}"
VENV="${{AUTOGRADER_VENV:-$ROOT/venv}}"
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 OMP_WAIT_POLICY=PASSIVE MPLBACKEND=Agg
if [ ! -x "$VENV/bin/python" ]; then
    mkdir -p "$ROOT/results"
    printf '%s\\n' '{{"score": 0.0, "output": "The autograder is not installed (no Python in its venv: setup.sh failed). This is not your fault: tell your instructor.", "stdout_visibility": "hidden", "tests": []}}' > "$ROOT/results/results.json"
    exit 0
fi
exec "$VENV/bin/python" -m autograder.grading.gradescope run --root "$ROOT" --notebook {notebook} \\
    {timeout_args} --memory-mb {memory_mb} --reference "$ROOT/reference"
"""


def timeout_args(timeouts: Mapping[str, float] | float) -> list[str]:
    """``course-il grade``'s ``--timeout`` options for these timeouts: one ``--timeout S`` when they are all
    the same, else ``--timeout ID=S`` per exercise."""
    if not isinstance(timeouts, Mapping):
        return ["--timeout", f"{float(timeouts):g}"]
    values = set(timeouts.values())
    if len(values) == 1:
        return ["--timeout", f"{values.pop():g}"]
    return [arg for ex, seconds in timeouts.items() for arg in ("--timeout", f"{ex}={seconds:g}")]


def write_bundle(notebook: str | Path, out: str | Path, *, timeout: float | None = None, memory_mb: int | None = None,
                 torch_spec: str = DEFAULT_TORCH_SPEC, torch_index: str = DEFAULT_TORCH_INDEX,
                 solutions: str | Path | None = None, wheel: str | Path | None = None) -> Bundle:
    """Write the autograder zip of one assignment to ``out``.

    ``solutions`` holds the reference notebook (default: ``solutions/`` of the checkout); ``wheel`` the kit's
    wheel (default: built from the checkout). ``timeout`` None gives each exercise its own timeout, lowered to fit
    the budget where needed (``bundle_timeouts``); seconds give every exercise that, refused when a run could
    then exceed the budget.
    """
    from autograder.limits import DEFAULT_MEMORY_MB

    stem = assignment_of(notebook)
    timeouts, note = bundle_timeouts(stem, None if timeout is None else float(timeout))
    exercises = len(timeouts)
    worst = worst_case_seconds(timeouts)
    comment = time_comment(stem, timeouts, note)
    memory_mb = DEFAULT_MEMORY_MB if memory_mb is None else int(memory_mb)
    solutions = Path(solutions) if solutions is not None else ROOT / "solutions"
    reference = solutions / f"{stem}.ipynb"
    if not reference.is_file():
        raise BundleError(f"no reference notebook {reference}: the bundle grades against the solution notebook "
                          "(give --solutions DIR)")
    out = Path(out)
    with tempfile.TemporaryDirectory(prefix="course_il_bundle_") as tmp:
        wheel_path = Path(wheel) if wheel is not None else build_wheel(Path(tmp))
        if not wheel_path.is_file() or wheel_path.suffix != ".whl":
            raise BundleError(f"{wheel_path} is not a wheel file")
        files = {
            "setup.sh": SETUP_SH.format(torch_spec=torch_spec, torch_index=torch_index, wheel=wheel_path.name,
                                        notebook=stem, time_comment=comment),
            "run_autograder": RUN_AUTOGRADER.format(notebook=stem, time_comment=comment,
                                                    timeout_args=" ".join(timeout_args(timeouts)), memory_mb=memory_mb),
        }
        out.parent.mkdir(parents=True, exist_ok=True)
        partial = out.with_name(out.name + ".partial")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
            for name, text in files.items():
                info = zipfile.ZipInfo(name, date_time=(2020, 1, 1, 0, 0, 0))
                info.external_attr = (0o100755 << 16)  # executable once unpacked
                info.compress_type = zipfile.ZIP_DEFLATED
                zf.writestr(info, text)
            zf.write(wheel_path, wheel_path.name)
            zf.write(reference, f"reference/{stem}.ipynb")
        os.replace(partial, out)
    return Bundle(out, stem, exercises, max(timeouts.values()), worst, wheel_path.name, timeouts, note)


# ------------------------------------------------------------------ run_autograder


def failure(message: str, seconds: float = 0.0) -> dict[str, Any]:
    """A 0-point results.json whose output says why (what Gradescope shows instead of "autograder failed")."""
    return {"score": 0.0, "execution_time": int(round(seconds)), "output": message, "visibility": "visible",
            "stdout_visibility": "hidden", "tests": []}


def submitted_notebooks(submission: Path) -> list[Path]:
    """The .ipynb files of the submission folder, subfolders too, but not hidden ones (.ipynb_checkpoints)."""
    if not submission.is_dir():
        return []
    return sorted(p for p in submission.rglob("*.ipynb")
                  if p.is_file() and not any(part.startswith((".", "__")) for part in p.relative_to(submission).parts))


def choose_notebook(submission: Path, notebook: str) -> tuple[Path | None, str]:
    """The one notebook to grade, and what to tell the student about the choice (or why there is none)."""
    found = submitted_notebooks(submission)
    want = f"{notebook}.ipynb"
    if not found:
        others = sorted(p.name for p in submission.rglob("*") if p.is_file()) if submission.is_dir() else []
        got = f" (the submission holds {', '.join(others[:10])})" if others else " (the submission is empty)"
        return None, f"No notebook was submitted{got}: upload {want}, the notebook you worked in."
    if len(found) == 1:
        return found[0], ""
    names = ", ".join(str(p.relative_to(submission)) for p in found)
    named = [p for p in found if p.name == want]
    if len(named) == 1:
        return named[0], (f"{len(found)} notebooks were submitted ({names}): graded {named[0].relative_to(submission)}, "
                          "the assignment's file; the others were not graded.")
    return None, (f"{len(found)} notebooks were submitted ({names}) and the grader cannot tell which one to grade: "
                  f"submit only {want}.")


def run(root: Path, notebook: str, *, timeout: float | Mapping[str, float], memory_mb: int, reference: Path | None,
        budget: float = RUN_BUDGET_SECONDS, python: str = sys.executable) -> dict[str, Any]:
    """Grade the submission below ``root`` and write ``root/results/results.json``; return what was written.

    ``timeout``: seconds for every exercise, or ``{exercise id: seconds}`` (the others keep their own)."""
    t0 = time.monotonic()
    results = root / "results" / "results.json"
    try:
        doc = _grade_submission(root, notebook, timeout=timeout, memory_mb=memory_mb, reference=reference,
                                budget=budget, python=python, t0=t0)
    except Exception as exc:  # whatever fails here, Gradescope still gets a results.json that says so
        doc = failure(f"The autograder failed ({type(exc).__name__}: {exc}). This is not your fault: tell your "
                      "instructor.")
    doc["execution_time"] = int(round(time.monotonic() - t0))
    doc.setdefault("stdout_visibility", "hidden")  # the grader's log is for the instructor
    results.parent.mkdir(parents=True, exist_ok=True)
    partial = results.with_name(".results.json.partial")
    partial.write_text(json.dumps(doc, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    os.replace(partial, results)  # replaces whatever a submission may have written there
    return doc


def _grade_submission(root: Path, notebook: str, *, timeout: float | Mapping[str, float], memory_mb: int,
                      reference: Path | None,
                      budget: float, python: str, t0: float) -> dict[str, Any]:
    from autograder.grading.runner import GradingError, identify

    chosen, note = choose_notebook(root / "submission", notebook)
    print(f"submission: {chosen or 'none'}{'; ' + note if note else ''}", flush=True)
    if chosen is None:
        return failure(note)
    try:
        found = identify(chosen)
    except GradingError:
        found = notebook  # not a notebook at all: `course-il grade` says so in its results
    if found != notebook:
        return failure(f"{chosen.name} is the notebook of {found}, but this assignment is {notebook}: "
                       f"submit {notebook}.ipynb.")
    cmd = [python, "-m", "autograder.cli", "grade", str(chosen), *timeout_args(timeout), "--memory-mb", str(memory_mb)]
    if reference is not None:  # the bundle's own wheel: a course-il grade with the instructor's path
        cmd += ["--reference", str(reference)]
    with tempfile.TemporaryDirectory(prefix="course_il_gradescope_") as tmp:
        os.chmod(tmp, 0o700)
        out_json = Path(tmp) / "results.json"
        cmd += ["--json", str(out_json)]
        print("$ " + " ".join(cmd), flush=True)
        left = budget - (time.monotonic() - t0)
        proc = subprocess.Popen(cmd, cwd=tmp, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                start_new_session=True)
        try:
            log, _ = proc.communicate(timeout=max(1.0, left))
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            log, _ = proc.communicate()
            print(log, flush=True)
            return failure(f"Grading took longer than {budget:.0f} s and was stopped, so that the run ends before "
                           f"Gradescope's {GRADESCOPE_LIMIT_SECONDS / 60:.0f} minutes. This is not your fault if your "
                           "code finishes in the notebook in a few minutes: tell your instructor.")
        print(log, flush=True)
        try:
            doc = json.loads(out_json.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            last = next((line for line in reversed(log.splitlines()) if line.strip()), "no output")
            return failure(f"The grader could not grade this submission (exit status {proc.returncode}: {last}). "
                           "This is not your fault: tell your instructor.")
    if note:
        doc["output"] = f"{note}\n{doc.get('output', '')}".rstrip()
    if proc.returncode == 3:
        doc["output"] = (f"{doc.get('output', '')}\nThe grader failed while judging an exercise: that is a bug in the "
                         "grader, not in your code; your instructor will regrade.").strip()
    return doc


def main(argv: list[str] | None = None) -> int:
    from autograder.grading.options import GradeOptions, add_option

    parser = argparse.ArgumentParser(prog="python -m autograder.grading.gradescope",
                                     description="run_autograder's grading of one Gradescope submission")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("run", help="grade ROOT/submission, write ROOT/results/results.json")
    p.add_argument("--root", type=Path, default=Path(os.environ.get("AUTOGRADER_ROOT", "/autograder")))
    p.add_argument("--notebook", required=True)
    add_option(p, "timeout", required=True, metavar="S|ID=S",
               help="as course-il grade --timeout: S for every exercise, ID=S for one (repeated)")
    add_option(p, "memory-mb", required=True, default=None, metavar=None, help=None)
    add_option(p, "reference", metavar=None, help=None)
    p.add_argument("--budget", type=float, default=RUN_BUDGET_SECONDS)
    args = parser.parse_args(argv)
    try:
        options = GradeOptions.from_args(args)
    except ValueError as exc:
        parser.error(str(exc))
    doc = run(args.root, args.notebook, timeout=options.timeout, memory_mb=options.memory_mb, reference=args.reference,
              budget=args.budget)
    print(f"results.json: {doc['score']:g} points, {len(doc.get('tests', []))} tests, {doc['execution_time']} s",
          flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
