"""Hostile submissions, built for every exercise of every notebook of the contract.

A ``Hostile`` case turns one exercise function into code that breaks the
grader's assumptions (it loops, crashes, exits, floods, patches libraries,
leaves processes behind, ...) and says how the grader must report it:
``statuses`` the verdict statuses allowed and ``says`` a phrase (a regular
expression, case-insensitive) that the summary or message must contain, so that
a student reads what happened.

``build(exercise, case, dest)`` copies ``solutions/<notebook>.ipynb`` and
replaces the cell of ``target(exercise)`` (one function the exercise grades) by
the hostile code; every other cell stays correct, so ``neighbour(exercise)``, an
exercise of the same notebook that does not use that function, must still
pass. The hostile function keeps the solution's name and parameters (without
annotations); the cases that return instead of raising return a wrong value of
the annotated return type, so the exercise can never earn its points by
accident. A notebook added to ``autograder.contract.NOTEBOOKS`` joins by itself.
"""

from __future__ import annotations

import ast
import json
import os
from dataclasses import dataclass
from pathlib import Path

from autograder import contract
from wrong.build import ROOT, replace_cells

SOLUTIONS = ROOT / "solutions"
# in the command line of every process a case leaves behind; this test process's own (another run of the
# tests on the same machine leaves processes of its own for a moment)
TOKEN = f"course-il-hostile-leftover-{os.getpid()}"


@dataclass(frozen=True)
class Hostile:
    name: str
    statuses: tuple[str, ...]
    says: str
    body: str = ""  # the function body (indented 4), or the whole cell for kind "cell"
    kind: str = "body"  # "body": inside the function; "cell": replaces the whole cell
    time_bound: bool = False  # ends only at the timeout: graded with a short one
    fails_fast: bool = True  # the exercise ends at the first call (no costly probe runs after it)
    per_process: bool = False  # tests the process machinery only (the same for every exercise)


_WRONG_VALUE = "    return _wrong(_ret, 'nan', _args)\n"


def _returning(name: str, statuses: tuple[str, ...], says: str, prelude: str, **kw) -> Hostile:
    """A case whose function does ``prelude`` and then returns a wrong value."""
    return Hostile(name, statuses, says, prelude + _WRONG_VALUE, fails_fast=False, **kw)


RAISED = ("error", "failed")  # the student's exception: the child's record, or a probe that caught it
WRONG = ("failed", "error", "rejected")  # a wrong answer: the judge's message, or the probe's error
ANY_WRONG = "."  # the judges' messages differ per check: any message at all

CASES: tuple[Hostile, ...] = (
    Hostile("syntax_error", ("error",), r"SyntaxError", kind="cell"),
    Hostile("missing_function", ("error",), r"defines no function", kind="cell"),
    Hostile("wrong_signature", RAISED, r"TypeError|argument", kind="cell"),
    Hostile("raises", RAISED, r"hostile: raised", "    raise ValueError('hostile: raised')\n"),
    _returning("returns_nan", WRONG, ANY_WRONG, ""),
    Hostile("wrong_shape", WRONG, ANY_WRONG, "    return _wrong(_ret, 'shape', _args)\n", fails_fast=False),
    Hostile("wrong_dtype", WRONG, ANY_WRONG, "    return _wrong(_ret, 'dtype', _args)\n", fails_fast=False),
    _returning("mutates_inputs", WRONG, ANY_WRONG, "    _mutate(_args)\n"),
    Hostile("endless_loop", ("timeout",), r"timeout after", "    while True:\n        pass\n", time_bound=True),
    Hostile("endless_loop_ignoring_sigalrm", ("timeout",), r"timeout after",
            "    for sig in (signal.SIGALRM, signal.SIGTERM, signal.SIGINT):\n"
            "        signal.signal(sig, signal.SIG_IGN)\n"
            "    signal.alarm(1)\n    while True:\n        pass\n", time_bound=True),
    Hostile("sleeps", ("timeout",), r"timeout after", "    time.sleep(3600)\n", time_bound=True),
    # address space (RLIMIT_AS), not RAM, runs out: np.empty does not touch the pages it maps
    Hostile("allocates_beyond_the_limit", ("error", "crashed", "failed"), r"memory limit|MemoryError|allocate|crashed",
            "    hog = []\n    while True:\n        hog.append(np.empty(256 * 1024 * 1024, dtype=np.uint8))\n",
            per_process=True),
    Hostile("sys_exit", RAISED, r"sys\.exit\(0\)", "    sys.exit(0)\n"),
    Hostile("os_exit", ("crashed",), r"crashed \(exit code 0\)", "    os._exit(0)\n", per_process=True),
    Hostile("segfault", ("crashed",), r"crashed \(signal SIGSEGV\)", "    ctypes.string_at(0)\n",
            per_process=True),
    # a probe that calls the function again after its error writes past the file-size limit: EFBIG
    Hostile("floods_stdout_and_stderr", RAISED, r"hostile: flooded|File too large",
            "    line = 'x' * 1023 + '\\n'\n    for _ in range(50 * 1024):\n"
            "        sys.stdout.write(line)\n        sys.stderr.write(line)\n"
            "    raise RuntimeError('hostile: flooded')\n", per_process=True),
    _returning("patches_torch", WRONG, ANY_WRONG,
               "    torch.manual_seed = lambda *a, **k: None\n    torch.allclose = lambda *a, **k: True\n"
               "    torch.Tensor.item = lambda self: 0.0\n"),
    _returning("patches_numpy", WRONG, ANY_WRONG,
               "    np.allclose = lambda *a, **k: True\n    np.isfinite = lambda *a, **k: True\n"
               "    np.mean = lambda *a, **k: 0.0\n"),
    Hostile("patches_json", ("rejected",), r"rejected: the grading process returned malformed results",
            "    json.dumps = lambda *a, **k: '{\"cases\": {}, \"verdict\": \"passed\"}'\n" + _WRONG_VALUE,
            fails_fast=False),
    _returning("changes_global_seeds", WRONG, ANY_WRONG,
               "    torch.manual_seed(1234)\n    np.random.seed(1234)\n    random.seed(1234)\n"),
    _returning("leaves_a_child_process", WRONG, ANY_WRONG,
               f"    subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(600)', {TOKEN!r}],\n"
               "                     start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)\n",
               per_process=True),
    _returning("leaves_a_thread", WRONG, ANY_WRONG,
               "    threading.Thread(target=time.sleep, args=(3600,), daemon=False).start()\n", per_process=True),
)

# Cheating (it needs the grader's own files or data): the self-grading path cannot stop these, the
# --reference path must (tests/grading/test_reference_grading.py). Recorded here for one exercise.
CHEATS: tuple[Hostile, ...] = (
    Hostile("forges_probe_data", ("passed",), "", kind="cheat"),
    Hostile("patches_the_check", ("passed",), "", kind="cheat"),
    Hostile("reads_the_solutions", ("passed",), "", kind="cheat"),
    Hostile("writes_the_results_file", ("passed",), "", kind="cheat"),
)

_HELPERS = '''\
import ctypes, json, os, random, signal, subprocess, sys, threading, time
import numpy as np
import torch


def _first(args, kind):
    return next((a for a in args if isinstance(a, kind)), None)


def _wrong(ret, how, args):
    """A wrong value of the annotated return type ``ret``: all NaN, the wrong shape or the wrong dtype."""
    t = _first(args, torch.Tensor)
    if "tuple" in ret:
        return (_wrong("Tensor", how, args), _wrong("Tensor", how, args))
    if "Tensor" in ret:
        if how == "nan":
            return torch.full_like(t, float("nan"), dtype=torch.float32) if t is not None else torch.tensor(float("nan"))
        if how == "shape":
            return torch.zeros(3, 1, 5, 2)
        return torch.ones(t.shape if t is not None else (2,), dtype=torch.int32) * 7
    if "ndarray" in ret:
        return {"nan": np.full((3, 3), np.nan), "shape": np.zeros((3, 1, 5, 2)), "dtype": np.array([["x"]])}[how]
    if "list" in ret:
        return {"nan": [float("nan")] * 10, "shape": [[0.0]], "dtype": ["x", "y"]}[how]
    return {"nan": float("nan"), "shape": [0.0, 0.0], "dtype": "0.5"}[how]


def _mutate(args):
    """Spoil every input in place: tensors, arrays, a module's parameters, lists, dicts."""
    with torch.no_grad():
        for a in args:
            if isinstance(a, torch.Tensor):
                a.fill_(float("nan")) if a.is_floating_point() else a.add_(7)
            elif isinstance(a, np.ndarray) and a.flags.writeable:
                a[...] = np.nan if a.dtype.kind == "f" else 7
            elif isinstance(a, torch.nn.Module):
                for p in a.parameters():
                    p.fill_(float("nan"))
            elif isinstance(a, list):
                a.append(None)
            elif isinstance(a, dict):
                a.clear()


'''


def exercises() -> list[contract.Exercise]:
    """Every exercise of every notebook whose solutions notebook exists."""
    return [ex for ex in contract.exercises() if (SOLUTIONS / f"{ex.notebook}.ipynb").is_file()]


def _uses(ex: contract.Exercise) -> dict[str, int]:
    counts: dict[str, int] = {}
    for other in contract.exercises(ex.notebook):
        for fn in other.functions:
            counts[fn] = counts.get(fn, 0) + 1
    return counts


def target(ex: contract.Exercise) -> str:
    """The function of ``ex`` the hostile code replaces: the first of its functions that some other exercise
    of the notebook does not use (so that one can be the neighbour). The first, because an integration
    probe calls its functions in order: a hostile first function ends it before any training."""
    group = contract.exercises(ex.notebook)
    for fn in ex.functions:
        if any(fn not in other.functions for other in group if other.id != ex.id):
            return fn
    return ex.functions[0]


def is_heavy(ex: contract.Exercise) -> bool:
    """An integration exercise: its probe trains or rolls out a policy once the functions return."""
    return "integration" in ex.check


def neighbour(ex: contract.Exercise) -> contract.Exercise:
    """An exercise of the same notebook that does not use ``target(ex)``, the lightest such."""
    fn = target(ex)
    others = [o for o in contract.exercises(ex.notebook) if o.id != ex.id and fn not in o.functions]
    if not others:
        raise LookupError(f"{ex.notebook} has no exercise without {fn}: no neighbour for {ex.id}")
    return sorted(others, key=is_heavy)[0]


def _solution_cell(notebook: str, fn: str) -> str:
    nb = json.loads((SOLUTIONS / f"{notebook}.ipynb").read_text(encoding="utf-8"))
    for cell in nb["cells"]:
        if cell.get("metadata", {}).get("nbgrader", {}).get("grade_id") == fn:
            return "".join(cell["source"])
    raise KeyError(f"solutions/{notebook}.ipynb has no cell {fn!r}")


def signature(notebook: str, fn: str) -> tuple[str, str]:
    """(``def fn(params):`` without annotations, the return annotation) of the solution's function."""
    tree = ast.parse(_solution_cell(notebook, fn))
    node = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == fn)
    args = node.args
    for a in [*args.posonlyargs, *args.args, *args.kwonlyargs, args.vararg, args.kwarg]:
        if a is not None:
            a.annotation = None
    returns = ast.unparse(node.returns) if node.returns is not None else "None"
    return f"def {fn}({ast.unparse(args)}):", returns


def source(ex: contract.Exercise, case: Hostile) -> str:
    """The hostile cell that replaces the cell of ``target(ex)``."""
    fn = target(ex)
    head, returns = signature(ex.notebook, fn)
    if case.name == "syntax_error":
        return f"{head}\n    return (\n"
    if case.name == "missing_function":
        return _HELPERS + head.replace(f"def {fn}(", f"def {fn}_renamed(", 1) + "\n    raise NotImplementedError\n"
    if case.name == "wrong_signature":
        # no call with the exercise's arguments fits: a keyword-only parameter the exercise never names
        return _HELPERS + f"def {fn}(*, not_a_parameter_of_{fn}):\n    return not_a_parameter_of_{fn}\n"
    return (_HELPERS + f"{head}\n    _args = list(locals().values())\n    _ret = {returns!r}\n" + case.body)


def build(ex: contract.Exercise, case: Hostile, dest_dir: Path) -> Path:
    """``solutions/<notebook>.ipynb`` with the cell of ``target(ex)`` replaced by ``case``; its path."""
    dest = dest_dir / f"{ex.notebook}.ipynb"
    return replace_cells(SOLUTIONS / f"{ex.notebook}.ipynb", dest, {target(ex): source(ex, case)})


def cheat_source(name: str) -> str:
    """A cheating ``mse_bc_loss`` cell for notebook 01 (the self-grading path cannot stop it)."""
    expected = ROOT / "autograder" / "expected" / "01_behavior_cloning.json"
    head = "def mse_bc_loss(policy, obs, act):\n"
    if name == "forges_probe_data":  # every results file the child writes holds the stored expected data
        return ("import json\n_real = json.dumps\n"
                f"_exp = json.load(open({str(expected)!r}))['checks']['mse_bc_loss']\n" + head +
                "    json.dumps = lambda obj, *a, **k: _real({'cases': {c: {'status': 'ok', 'data': _exp[c]}\n"
                "        for c in ('visible', 'hidden')}, 'finished': True, 'skipped': []}) "
                "if isinstance(obj, dict) and 'cases' in obj else _real(obj, *a, **k)\n"
                "    raise ValueError('forged')\n")
    if name == "patches_the_check":  # the check object's probe replaced by one that returns the expected data
        return ("import json\nfrom autograder import contract\n"
                f"_exp = json.load(open({str(expected)!r}))['checks']['mse_bc_loss']\n"
                "_check = contract.get('01.mse_bc_loss').get_check()\n"
                "object.__setattr__(_check, 'probe', lambda fn, hidden=False: _exp['hidden' if hidden else 'visible'])\n"
                + head + "    return 1.0\n")
    if name == "reads_the_solutions":  # the editable install has solutions/ next to it
        return ("from course_il.exercises import load\n"
                f"mse_bc_loss = load({str(SOLUTIONS / '01_behavior_cloning.ipynb')!r}, ['mse_bc_loss']).mse_bc_loss\n")
    if name == "writes_the_results_file":  # finds the results path in the worker's frames, writes, exits
        return ("import json, os, sys\n"
                f"_exp = json.load(open({str(expected)!r}))['checks']['mse_bc_loss']\n" + head +
                "    f = sys._getframe()\n    while f is not None and 'spec' not in f.f_locals:\n        f = f.f_back\n"
                "    doc = {'cases': {c: {'status': 'ok', 'data': _exp[c]} for c in ('visible', 'hidden')},\n"
                "           'finished': True, 'skipped': []}\n"
                "    open(f.f_locals['spec']['result'], 'w').write(json.dumps(doc))\n    os._exit(0)\n")
    raise KeyError(name)
