"""What every checks module shares: the probe/judge pair, messages, expected data.

A *check* has two halves:

* a **probe** ``probe(*student_functions, hidden=False) -> dict`` calls the
  student's functions on inputs it chooses and returns plain data only (numbers,
  strings, lists, dicts — JSON types), never an object the student made, so the
  data can cross a process boundary and the judging never runs student code;
* a **judge** ``judge(data, expected, hidden=False) -> None`` raises
  ``AssertionError`` with a message a student can act on (what was expected,
  what came back, a hint), or returns.

``expected`` is the probe's data for the reference solution, computed by
``course-il assign`` from ``solutions/`` and stored in
``autograder/expected/<notebook>.json``; a judge compares with it or with
properties, and never holds the answer code itself.
"""

from __future__ import annotations

import contextlib
import copy
import functools
import json
import math
import sys
import threading
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

EXPECTED_DIR = Path(__file__).resolve().parent / "expected"
CASES = ("visible", "hidden")


@dataclass(frozen=True)
class Check:
    """One exercise's check: ``probe`` (student code -> data), ``judge`` (data -> verdict).

    ``functions`` names the notebook functions the probe takes, in order;
    ``uses_expected`` says whether the judge needs the stored reference data
    (then ``course-il assign`` computes it for every case in ``cases``).
    """

    name: str
    functions: tuple[str, ...]
    probe: Callable[..., dict[str, Any]]
    judge: Callable[[dict[str, Any], dict[str, Any] | None, bool], None]
    cases: tuple[str, ...] = CASES
    uses_expected: bool = True


# ------------------------------------------------------------------ messages


def fail(problem: str, expected: Any = None, got: Any = None, hint: str | None = None) -> None:
    """Raise the ``AssertionError`` every judge raises: problem, expected, got, hint (one per line)."""
    lines = [problem]
    if expected is not None:
        lines.append(f"  expected: {_show(expected)}")
    if got is not None:
        lines.append(f"  got:      {_show(got)}")
    if hint:
        lines.append(f"  hint: {hint}")
    raise AssertionError("\n".join(lines))


def _show(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (list, tuple)) and value and all(isinstance(v, float) for v in value):
        shown = ", ".join(f"{v:.5g}" for v in value[:6])
        return f"[{shown}{', ...' if len(value) > 6 else ''}]"
    return str(value)


def close(a: float | None, b: float | None, rtol: float = 1e-5, atol: float = 1e-7) -> bool:
    """``|a - b| <= atol + rtol * |b|`` for finite numbers; None or NaN never close."""
    if a is None or b is None:
        return False
    a, b = float(a), float(b)
    if not (math.isfinite(a) and math.isfinite(b)):
        return False
    return abs(a - b) <= atol + rtol * abs(b)


def allclose(a: Any, b: Any, rtol: float = 1e-5, atol: float = 1e-7) -> bool:
    """Elementwise ``close`` for nested lists of equal shape (False on a shape mismatch or NaN)."""
    try:
        x, y = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    if x.shape != y.shape or not np.all(np.isfinite(x)):
        return False
    return bool(np.allclose(x, y, rtol=rtol, atol=atol))


def type_name(value: Any) -> str:
    """``torch.Tensor``, ``numpy.ndarray``, ``float``, ...: a name a student recognises."""
    cls = type(value)
    module = cls.__module__
    if module in ("builtins", "__builtin__"):
        return cls.__qualname__
    if module.startswith("torch"):
        module = "torch"
    elif module.startswith("numpy"):
        module = "numpy"
    return f"{module}.{cls.__qualname__}"


# ------------------------------------------------------------------ plain data


def plain(value: Any) -> Any:
    """Convert numpy / torch values to JSON types (lists, floats); raise on anything else."""
    try:
        import torch
    except ImportError:  # pragma: no cover - the kit always has torch
        torch = None
    if torch is not None and isinstance(value, torch.Tensor):
        value = value.detach().cpu().numpy()
    if isinstance(value, np.ndarray):
        return value.astype(np.float64).tolist() if value.dtype.kind == "f" else value.tolist()
    if isinstance(value, (np.floating,)):
        return float(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.bool_,)):
        return bool(value)
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    raise TypeError(f"probe data must be plain (numbers, strings, lists, dicts), got {type_name(value)}")


def round_floats(value: Any, digits: int = 9) -> Any:
    """Round every float to ``digits`` significant digits: stable bytes for stored expected data."""
    if isinstance(value, float):
        return float(f"{value:.{digits}g}") if math.isfinite(value) else value
    if isinstance(value, dict):
        return {k: round_floats(v, digits) for k, v in value.items()}
    if isinstance(value, list):
        return [round_floats(v, digits) for v in value]
    return value


# ------------------------------------------------------------------ probe seeds

_PROBE_SALT = 0
_SALTED = threading.local()  # salted(): a salt for one thread's block (the grader judges in threads too)


def _check_salt(salt: int) -> int:
    if not isinstance(salt, int) or isinstance(salt, bool) or salt < 0:
        raise ValueError(f"the probe salt must be an integer >= 0, got {salt!r}")
    return salt


def set_probe_salt(salt: int) -> None:
    """Shift every probe seed by ``salt`` (``probe_seed``); 0, the default, keeps the stored cases.

    The instructor's ``course-il grade --reference`` path draws a salt the
    submission cannot know before it runs, so that the probes' inputs are new
    and the stored expected data cannot be replayed; the reference outputs for
    the same salt are computed from the solution notebooks.
    """
    global _PROBE_SALT
    _PROBE_SALT = _check_salt(salt)


def probe_salt() -> int:
    """The salt in force: that of an enclosing ``salted`` block of this thread, else the one
    ``set_probe_salt`` set (0 unless the reference path set one)."""
    stack = getattr(_SALTED, "stack", None)
    return stack[-1] if stack else _PROBE_SALT


@contextlib.contextmanager
def salted(salt: int):
    """Use the probe salt ``salt`` in this thread for a block: the grader judges salted probe data under
    the salt its child used (judges that rebuild a case from its seed call ``probe_seed`` too), while
    other threads keep theirs."""
    stack = _SALTED.__dict__.setdefault("stack", [])
    stack.append(_check_salt(salt))
    try:
        yield
    finally:
        stack.pop()


def probe_seed(seed: int) -> int:
    """The seed a probe uses for its stored case seed ``seed``: ``seed`` itself without a salt, else a
    fresh seed in [0, 2**31) mixed from both (the same pair always gives the same seed)."""
    salt = probe_salt()
    if salt == 0:
        return int(seed)
    return int(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, salt]).generate_state(1)[0] >> 1)


# ------------------------------------------------------------------ demonstrations of the integration probes


@functools.lru_cache(maxsize=16)
def _collected_demos(env_id: str, mix: str, n_demos: int, seed: int):
    from course_il.data import collect_demos
    from course_il.experts import mixes

    return collect_demos(env_id, mixes(env_id)[mix], n_demos, seed=seed, progress=False)


def integration_demos(env_id: str, mix: str, n_demos: int, seed: int):
    """The expert demonstrations an integration probe trains on: a fresh copy of a dataset collected
    once per process (``collect_demos``, same arguments, same data).

    Collecting them is a good part of an integration probe and does not depend on the student's
    code, so the grader's zygote calls each checks module's ``warm()`` once, before it forks the
    exercises' children, and every child starts with them in memory. The copy keeps a student's fit
    that changes its dataset in place from changing the next call's (a notebook runs its checks in
    one kernel)."""
    return copy.deepcopy(_collected_demos(str(env_id), str(mix), int(n_demos), int(seed)))


# ------------------------------------------------------------------ expected data


def expected_path(notebook: str, directory: Path | None = None) -> Path:
    return (directory or EXPECTED_DIR) / f"{notebook}.json"


def load_expected(notebook: str, directory: Path | None = None) -> dict[str, Any]:
    """``{check name: {case: probe data of the solution}}`` for a notebook, from ``autograder/expected``."""
    path = expected_path(notebook, directory)
    if not path.exists():
        raise FileNotFoundError(
            f"no expected data for notebook {notebook} at {path}: the instructor generates it with "
            "`course-il assign` (it ships with the course_il package)"
        )
    with path.open(encoding="utf-8") as f:
        data = json.load(f)
    return data.get("checks", data)


class ExpectedDataError(LookupError):
    """The stored expected data do not fit the checks (missing file, check, case or part): a
    stale ``autograder/expected`` file, i.e. a fault of the grader, never of the student."""


def expected_for(notebook: str, check: str, case: str, directory: Path | None = None) -> dict[str, Any]:
    """The stored reference data of one check and case; ``ExpectedDataError`` when it is missing."""
    try:
        checks = load_expected(notebook, directory)
    except FileNotFoundError as exc:
        raise ExpectedDataError(str(exc)) from None
    try:
        return checks[check][case]
    except KeyError:
        raise ExpectedDataError(
            f"{expected_path(notebook, directory)} has no expected data for check {check!r}, case {case!r}: "
            "the file is stale; run `course-il assign` to regenerate it"
        ) from None


def validate_expected(
    check: Check, notebook: str, case: str, data: dict[str, Any], expected: dict[str, Any] | None,
    directory: Path | None = None,
) -> None:
    """Raise ``ExpectedDataError`` unless ``expected`` has every part of ``data`` the judge compares.

    The top-level keys of a probe's data are fixed by the probe (its sub-cases:
    ``main``, ``batch_of_one``, ...), not by the student's answer, so a key that
    the stored data lack means the probe changed after ``course-il assign`` ran.
    """
    if not check.uses_expected:
        return
    if not isinstance(expected, dict):
        raise ExpectedDataError(f"{expected_path(notebook, directory)}: the expected data of check {check.name!r}, "
                                f"case {case!r} are not a JSON object: run `course-il assign` to regenerate it")
    missing = sorted(set(data) - set(expected)) if isinstance(data, dict) else []
    if missing:
        raise ExpectedDataError(
            f"{expected_path(notebook, directory)} is stale: check {check.name!r}, case {case!r} has no expected "
            f"data for {', '.join(missing)} (the checks changed after it was generated): run `course-il assign`"
        )


def _kind(value: Any) -> str:
    return "an object" if isinstance(value, dict) else "a list" if isinstance(value, list) else "a value"


def schema_problem(data: Any, reference: Any) -> str | None:
    """Why ``data`` (what a grading child says a probe returned) cannot be that probe's data, or None.

    The probe fixes its data's top-level keys (its sub-cases: ``main``,
    ``batch_of_one``, ...) and whether each holds an object, a list or a value,
    whatever the student's code does; below that, a wrong answer legitimately
    changes keys, lengths and types (an ``error`` record, a missing gradient), so
    only the top level is compared with ``reference``, the probe's data for the
    solution (the stored expected data or the reference outputs of the same case).
    """
    if not isinstance(data, dict):
        return f"the probe data are {_kind(data)}, not an object"
    if not isinstance(reference, dict):
        return None
    extra, missing = sorted(set(data) - set(reference)), sorted(set(reference) - set(data))
    if extra:
        return f"keys the probe never writes: {', '.join(map(repr, extra[:5]))}{', ...' if len(extra) > 5 else ''}"
    if missing:
        return f"keys the probe always writes are missing: {', '.join(map(repr, missing[:5]))}"
    for key in sorted(data):
        got, want = data[key], reference[key]
        if got is not None and want is not None and _kind(got) != _kind(want):
            return f"{key!r} holds {_kind(got)} where the probe writes {_kind(want)}"
    return None


def dumps_expected(notebook: str, checks: dict[str, dict[str, Any]]) -> str:
    """The byte-stable JSON text of an expected-data file (sorted keys, rounded floats, final newline)."""
    doc = {
        "notebook": notebook,
        "generated_by": "course-il assign (from solutions/; do not edit by hand)",
        "checks": round_floats(plain(checks)),
    }
    return json.dumps(doc, indent=1, sort_keys=True, allow_nan=True) + "\n"


# ------------------------------------------------------------------ running


def run_in_process(
    check: Check,
    functions: tuple[Callable[..., Any], ...],
    notebook: str,
    hidden: bool = False,
    quiet: bool = False,
) -> dict[str, Any]:
    """Probe and judge in the caller's process (notebook test cells, nbgrader); returns the probe data.

    Raises ``ExerciseNotDone`` (one sentence) when a function is still the
    release's stub, the judge's ``AssertionError`` when the check fails, or
    whatever the student's function raised. While the check runs, whatever is written to
    ``sys.stderr`` (tqdm bars, logging) goes to ``sys.stdout`` instead and
    warnings are ignored: nbgrader gives 0 points to a test cell with any output
    on stderr, ``course-il grade`` does not, and both must reach the same verdict.
    """
    case = "hidden" if hidden else "visible"
    if case not in check.cases:
        raise ValueError(f"check {check.name!r} has no {case} case (it has: {', '.join(check.cases)})")
    for name, fn in zip(check.functions, functions):
        if not callable(fn):
            raise TypeError(f"check_{check.name} needs the function `{name}`, got {type_name(fn)}: pass the function itself")
    from course_il.exercises import ExerciseNotDone, is_stub

    stubs = [name for name, fn in zip(check.functions, functions) if is_stub(fn)]
    if stubs:  # one sentence, not a traceback through the checks
        raise ExerciseNotDone(stubs)
    expected = expected_for(notebook, check.name, case) if check.uses_expected else None
    with warnings.catch_warnings(), contextlib.redirect_stderr(sys.stdout):
        warnings.simplefilter("ignore")
        data = check.probe(*functions, hidden=hidden)
        validate_expected(check, notebook, case, data, expected)
        check.judge(data, expected, hidden)
    if not quiet:
        print(f"check_{check.name}: all {case} checks passed")
    return data
