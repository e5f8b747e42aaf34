"""nbgrader glue: build the student release from ``solutions/`` and the expected data.

One nbgrader *assignment* per notebook, named after the notebook's stem
(``01_behavior_cloning``), in a course directory built in a temporary folder::

    <tmp>/nbgrader_config.py          (a copy of autograder/nbgrader_config.py)
    <tmp>/source/01_behavior_cloning/01_behavior_cloning.ipynb

``nbgrader generate_assignment`` strips the solutions and hidden tests, clears
the outputs, locks the test cells and records their checksums. The release is
then normalised (each stub names its exercise) and written with a fixed JSON
layout, so the same solutions always give the same bytes.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

COURSE_ID = "course_il"
FORBIDDEN_MARKERS = ("BEGIN SOLUTION", "END SOLUTION", "HIDDEN TESTS")
NBGRADER_STUB = "raise NotImplementedError()"
TEXT_STUB = ("> \u270f\ufe0f **Your answer** (written, graded by hand): double-click this cell, replace the line "
             "below with your answer, then Shift+Enter.\n\n"
             "YOUR ANSWER HERE")

# the course directory's nbgrader_config.py (timeouts, stderr, the stubs above): one file, also what
# `course-il assign --course-dir DIR` gives the instructor
NBGRADER_CONFIG = Path(__file__).resolve().parents[1] / "nbgrader_config.py"


class ReleaseError(RuntimeError):
    """nbgrader failed, or a notebook cannot be released; the message says which and why."""


def solution_notebooks(solutions: str | Path) -> list[Path]:
    """The ``*.ipynb`` files of a solutions folder, sorted (checkpoints ignored)."""
    solutions = Path(solutions)
    if not solutions.is_dir():
        raise ReleaseError(f"solutions folder {solutions} does not exist (give it with --solutions DIR)")
    found = sorted(p for p in solutions.glob("*.ipynb") if not p.name.startswith("."))
    if not found:
        raise ReleaseError(f"no notebooks (*.ipynb) in {solutions}")
    return found


def nbgrader_env() -> dict[str, str]:
    """The environment for nbgrader's commands: it calls ``alembic`` from PATH, so the
    interpreter's own bin folder goes first even when the venv is not activated."""
    env = dict(os.environ)
    bindir = str(Path(sys.executable).parent)
    env["PATH"] = os.pathsep.join([bindir, env.get("PATH", "")])
    env.setdefault("OMP_NUM_THREADS", "1")
    env.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    env.setdefault("MPLBACKEND", "Agg")
    env.setdefault("COURSE_IL_FAST", "1")
    return env


def run_nbgrader(args: list[str], course_dir: Path, timeout: float | None = 1800) -> subprocess.CompletedProcess[str]:
    """Run ``python -m nbgrader ARGS`` in ``course_dir``; ``ReleaseError`` with its log on failure."""
    cmd = [sys.executable, "-m", "nbgrader", *args]
    proc = subprocess.run(cmd, cwd=course_dir, env=nbgrader_env(), capture_output=True, text=True, timeout=timeout)
    log = proc.stdout + proc.stderr
    if proc.returncode != 0 or "[ERROR]" in log or "| ERROR]" in log:
        raise ReleaseError(f"nbgrader {' '.join(args)} failed (exit code {proc.returncode}):\n{log[-4000:]}")
    return proc


def make_course_dir(root: str | Path, notebooks: Iterable[str | Path]) -> Path:
    """An nbgrader course directory at ``root`` with ``source/<stem>/<stem>.ipynb`` per notebook and the
    kit's ``nbgrader_config.py`` (an existing one, perhaps edited by the instructor, is kept)."""
    root = Path(root).resolve()
    root.mkdir(parents=True, exist_ok=True)
    if not (root / "nbgrader_config.py").exists():
        shutil.copyfile(NBGRADER_CONFIG, root / "nbgrader_config.py")
    for nb in notebooks:
        nb = Path(nb)
        dest = root / "source" / nb.stem
        dest.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(nb, dest / nb.name)
    return root


def generate_assignment(course_dir: Path, assignment: str) -> Path:
    """``nbgrader generate_assignment``; returns the release folder of the assignment."""
    return generate_assignments(course_dir, [assignment])[assignment]


def generate_assignments(course_dir: Path, assignments: list[str]) -> dict[str, Path]:
    """``generate_assignment`` for each of ``assignments``; their release folders by name.

    When the course's ``source/`` holds exactly these assignments, one ``nbgrader generate_assignment "*"``
    releases them all (one nbgrader start instead of one per notebook: about 7 s for eight notebooks instead
    of 28). A course directory that holds other assignments too (an instructor's own) is released one
    assignment at a time, so theirs are left as they are.
    """
    sources = {p.name for p in (course_dir / "source").iterdir() if p.is_dir()}
    together = len(assignments) > 1 and sources == set(assignments)
    for name in ["*"] if together else assignments:
        run_nbgrader(["generate_assignment", name, "--create", "--force"], course_dir)
    out = {name: course_dir / "release" / name for name in assignments}
    missing = [name for name, folder in out.items() if not folder.is_dir()]
    if missing:
        raise ReleaseError(f"nbgrader generate_assignment wrote no release folder for {', '.join(missing)}")
    return out


def _stub_message(cell: dict[str, Any]) -> str | None:
    from course_il.exercises import defined_functions  # the loader's own reading of a cell

    src = "".join(cell["source"]) if isinstance(cell["source"], list) else cell["source"]
    names = defined_functions(src)
    grade_id = cell.get("metadata", {}).get("nbgrader", {}).get("grade_id", "")
    what = " and ".join(f"`{n}`" for n in names) if names else f"`{grade_id}`"
    return f'raise NotImplementedError("exercise {what}: not done yet")'


def normalise_release(nb: dict[str, Any]) -> dict[str, Any]:
    """Outputs cleared, execution counts reset, stubs that name their exercise; nbgrader metadata kept."""
    for cell in nb["cells"]:
        if cell.get("cell_type") == "code":
            cell["outputs"] = []
            cell["execution_count"] = None
        nbg = cell.get("metadata", {}).get("nbgrader", {})
        # Only free solution code cells (neither graded nor locked) get the named stub: nbgrader
        # restores and verifies the others against its gradebook.
        if cell.get("cell_type") == "code" and nbg.get("solution") and not nbg.get("grade") and not nbg.get("locked"):
            src = "".join(cell["source"]) if isinstance(cell["source"], list) else cell["source"]
            if NBGRADER_STUB in src:
                cell["source"] = src.replace(NBGRADER_STUB, _stub_message(cell))
                if "checksum" in nbg:  # keep the metadata consistent with the new stub
                    import nbformat
                    from nbgrader.utils import compute_checksum

                    nbg["checksum"] = compute_checksum(nbformat.from_dict(cell))
    return nb


def dumps_notebook(nb: dict[str, Any]) -> str:
    """The notebook as nbformat writes it (sorted keys, indent 1), with a final newline."""
    import nbformat

    text = nbformat.writes(nbformat.from_dict(nb), version=4)
    return text if text.endswith("\n") else text + "\n"


def build_release(solutions: str | Path, out_dir: str | Path, course_dir: str | Path | None = None) -> list[Path]:
    """Release every notebook of ``solutions`` through nbgrader into ``out_dir``; returns the files written.
    With ``course_dir`` the nbgrader course directory is that folder and is kept (its gradebook too), and
    its ``release/<stem>/<stem>.ipynb`` is the same file as ``out_dir/<stem>.ipynb``."""
    notebooks = solution_notebooks(solutions)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    with tempfile.TemporaryDirectory(prefix="course_il_nbgrader_") as tmp:
        course = make_course_dir(course_dir or Path(tmp) / "course", notebooks)
        releases = generate_assignments(course, [nb.stem for nb in notebooks])
        for nb_path in notebooks:
            release = releases[nb_path.stem]
            released = json.loads((release / nb_path.name).read_text(encoding="utf-8"))
            text = dumps_notebook(normalise_release(released))
            for marker in FORBIDDEN_MARKERS:
                if marker in text:
                    raise ReleaseError(f"the release of {nb_path.name} still contains {marker!r}: is a "
                                       "### BEGIN/END marker misspelt or missing its pair in the solutions notebook?")
            dest = out_dir / nb_path.name
            dest.write_text(text, encoding="utf-8")
            written.append(dest)
            if course_dir is not None:
                (release / nb_path.name).write_text(text, encoding="utf-8")
                written.append(release / nb_path.name)
    return written


# ------------------------------------------------------------------ expected data


def compute_expected(solutions: str | Path, out_dir: str | Path) -> list[Path]:
    """Run the probes on the solutions' functions; write ``<out_dir>/<notebook>.json`` per graded notebook
    whose solutions notebook is in ``solutions`` (the others are skipped with a note on stderr)."""
    import torch

    from autograder import contract
    from autograder.core import dumps_expected
    from course_il.exercises import load

    torch.set_num_threads(1)
    solutions, out_dir = Path(solutions), Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    present = [stem for stem in contract.NOTEBOOKS if (solutions / f"{stem}.ipynb").exists()]
    if not present:
        raise ReleaseError(f"{solutions} holds none of the graded notebooks ({', '.join(contract.NOTEBOOKS)})")
    for stem in contract.NOTEBOOKS:
        path = solutions / f"{stem}.ipynb"
        if stem not in present:  # a folder with some of the notebooks: the others' data are left alone
            print(f"note: the contract grades {stem} but {path} does not exist: its expected data are not "
                  "regenerated", file=sys.stderr)
            continue
        checks: dict[str, dict[str, Any]] = {}
        for ex in contract.exercises(stem):
            check = ex.get_check()
            if not check.uses_expected or check.name in checks:
                continue
            fns = load(path, check.functions)
            checks[check.name] = {
                case: check.probe(*(fns[n] for n in check.functions), hidden=case == "hidden") for case in check.cases
            }
        dest = out_dir / f"{stem}.json"
        dest.write_text(dumps_expected(stem, checks), encoding="utf-8")
        written.append(dest)
    return written


# ------------------------------------------------------------------ comparison

FLOAT32_EPS = 2.0 ** -23  # the spacing of float32 numbers in [1, 2)
# How far two correct machines may land apart, in float32 steps at an array's scale. Another CPU
# (AVX-512, AVX2, NEON), BLAS or thread count sums in another order. Measured on the kit's expected data
# with torch's vectorised kernels switched off (ATEN_CPU_CAPABILITY=default): 37 steps at most, in the
# standard deviation of a few samples; 256 leaves a margin, while a change of the solutions moves
# numbers by far more than 3e-5 of their array's scale.
EXPECTED_ULPS = 256


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _magnitude(x: Any) -> float:
    """The largest finite absolute number in ``x`` (nested lists and dicts); 0.0 if there is none."""
    if isinstance(x, (dict, list)):
        return max((_magnitude(v) for v in (x.values() if isinstance(x, dict) else x)), default=0.0)
    return abs(float(x)) if _is_number(x) and math.isfinite(x) else 0.0


def _is_array(x: Any) -> bool:
    """A list of numbers, or of such lists: what a tensor becomes in the expected data."""
    return isinstance(x, list) and all(_is_number(v) or _is_array(v) for v in x)


def first_difference(a: Any, b: Any, ulps: float = EXPECTED_ULPS, scale: float = 0.0, path: str = "",
                     in_array: bool = False) -> str | None:
    """Where ``a`` (fresh) differs from ``b`` (committed) by more than ``ulps`` float32 steps, or None.

    A float's scale is that of the array it belongs to (the largest absolute value of the whole
    nested list), or its own for a float alone; an array of zeros or a zero takes the scale of the
    record around it. Keys, strings, integers, booleans and shapes must match exactly; NaN matches NaN.
    """
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            return f"{path or '/'}: keys {sorted(set(a) ^ set(b))} on one side only"
        scale = _magnitude(b) or scale
        return next((d for k in sorted(a) if (d := first_difference(a[k], b[k], ulps, scale, f"{path}/{k}"))), None)
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f"{path}: {len(a)} entries against {len(b)}"
        if not in_array:
            scale, in_array = _magnitude(b) or scale, _is_array(b)
        return next((d for i, (x, y) in enumerate(zip(a, b))
                     if (d := first_difference(x, y, ulps, scale, f"{path}[{i}]", in_array))), None)
    if (isinstance(a, float) or isinstance(b, float)) and _is_number(a) and _is_number(b):
        if a != a and b != b:
            return None
        step = FLOAT32_EPS * (scale if in_array else (abs(b) or scale))
        if abs(a - b) <= ulps * step:
            return None
        steps = f"{abs(a - b) / step:.0f}" if step else "any number of"
        return f"{path}: {a!r} against {b!r}, {steps} float32 steps at its scale (tolerance {ulps:g})"
    return None if a == b and type(a) is type(b) else f"{path}: {a!r} against {b!r}"


def compare_trees(fresh: dict[str, Path], committed: dict[str, Path], ulps: float = EXPECTED_ULPS) -> list[str]:
    """Differences between freshly generated and committed files: one line per file.

    Notebooks must match byte for byte. Expected-data JSON must match in its keys, strings and
    integers, and in its floats to ``ulps`` float32 steps at each array's scale (``first_difference``):
    another CPU, BLAS or thread count sums in another order, which is no reason to fail.
    """
    problems = []
    for name in sorted(set(fresh) | set(committed)):
        if name not in committed:
            problems.append(f"{name}: missing from the repository (run `course-il assign` and commit it)")
            continue
        if name not in fresh:
            problems.append(f"{name}: not generated from solutions/ any more (delete it, or restore its source)")
            continue
        new, old = fresh[name].read_bytes(), committed[name].read_bytes()
        if new == old:
            continue
        if name.endswith(".json"):
            try:
                where = first_difference(json.loads(new), json.loads(old), ulps)
            except json.JSONDecodeError:
                where = "not valid JSON"
            if where is None:
                continue
            problems.append(f"{name}: expected data differ from what the solutions give now (first at {where})")
        else:
            import difflib

            diff = list(difflib.unified_diff(old.decode("utf-8", "replace").splitlines(),
                                             new.decode("utf-8", "replace").splitlines(),
                                             "committed", "regenerated", n=0, lineterm=""))
            changed = [d for d in diff if d[:1] in "+-" and not d.startswith(("+++", "---"))]
            shown = "\n      ".join(changed[:6])
            problems.append(f"{name}: differs from the regenerated release ({len(changed)} changed lines)\n      {shown}")
    return problems


def marker_problems(notebooks_dir: str | Path) -> list[str]:
    """Files in the release that still contain a solution or hidden-test marker."""
    found = []
    for path in sorted(Path(notebooks_dir).glob("*.ipynb")):
        text = path.read_text(encoding="utf-8", errors="replace")
        for marker in FORBIDDEN_MARKERS:
            if marker in text:
                found.append(f"{path}: contains {marker!r}: answers must never reach the release")
    return found


# ------------------------------------------------------------------ autograding with nbgrader


def submit(course_dir: Path, assignment: str, student: str, notebook: str | Path) -> Path:
    """Place ``notebook`` as ``submitted/<student>/<assignment>/<assignment>.ipynb`` (what ``nbgrader collect`` does)."""
    dest = course_dir / "submitted" / student / assignment
    dest.mkdir(parents=True, exist_ok=True)
    target = dest / f"{assignment}.ipynb"
    shutil.copyfile(notebook, target)
    return target


def autograde(course_dir: Path, assignment: str, timeout: float | None = 1800) -> subprocess.CompletedProcess[str]:
    """``nbgrader autograde ASSIGNMENT --create``: executes every submission (notebooks run their fast profile)."""
    return run_nbgrader(["autograde", assignment, "--create", "--force"], course_dir, timeout=timeout)


def export_grades(course_dir: Path) -> list[dict[str, str]]:
    """``nbgrader export`` to CSV, read back as one dict per (assignment, student)."""
    import csv

    out = course_dir / "grades.csv"
    run_nbgrader(["export", "--to", str(out)], course_dir)
    with out.open(newline="") as f:
        return list(csv.DictReader(f))


def cell_grades(course_dir: Path, assignment: str, student: str) -> dict[str, tuple[float | None, float]]:
    """Per grade cell of one autograded submission: ``{grade_id: (score, max_score)}`` from the gradebook."""
    from nbgrader.api import Gradebook

    with Gradebook(f"sqlite:///{course_dir / 'gradebook.db'}") as gb:
        sub = gb.find_submission(assignment, student)
        return {g.name: (g.score, g.max_score) for nb in sub.notebooks for g in nb.grades}
