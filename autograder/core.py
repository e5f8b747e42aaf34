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
import io
import json
import math
import sys
import threading
import time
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
    (then ``course-il assign`` computes it for every case in ``cases``);
    ``stand_ins`` names the earlier exercises the probe replaces by a correct
    stand-in when the student's own fails its check (``install_stand_ins``).
    ``points`` are the exercise's (those of its nbgrader test cell ``test_<name>``);
    ``timeout`` its wall-clock seconds in ``course-il grade`` when no ``--timeout`` is
    given (None: ``limits.DEFAULT_TIMEOUT``) and ``measured`` the seconds its grading
    took (None: ``contract.MEASURED_UNIT``), which ``autograder.contract`` lists.
    """

    name: str
    functions: tuple[str, ...]
    probe: Callable[..., dict[str, Any]]
    judge: Callable[[dict[str, Any], dict[str, Any] | None, bool], None]
    cases: tuple[str, ...] = CASES
    uses_expected: bool = True
    stand_ins: tuple[str, ...] = ()
    points: float = 0
    timeout: float | None = None
    measured: float | None = None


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


def require_expected(expected: dict[str, Any] | None, judge: str) -> None:
    """Refuse to judge without the reference solution's data: ``ValueError`` naming ``judge`` when ``expected``
    is None (a judge that compares with the stored expected data was called without them)."""
    if expected is None:
        raise ValueError(f"{judge} needs the expected data of the reference solution")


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


def loss_record(out: Any, model: Any, grads: Callable[[Any], Any] | None = None) -> dict[str, Any]:
    """What a student's loss function returned, as plain data for a judge: ``type``; for a tensor its
    ``shape``, ``requires_grad`` and ``value`` (one element's), and after ``out.backward()`` which of
    ``model``'s parameters got a non-zero gradient (``grads``; ``grads(model)`` instead where given) or the
    error it raised (``backward_error``); for anything else ``value`` as a float, or None."""
    import torch

    rec: dict[str, Any] = {"type": type_name(out)}
    if isinstance(out, torch.Tensor):
        rec.update(shape=list(out.shape), requires_grad=bool(out.requires_grad),
                   value=float(out.detach().reshape(-1)[0]) if out.numel() == 1 else None)
        if out.requires_grad and out.numel() == 1:
            try:
                out.backward()
                rec["grads"] = (grads(model) if grads is not None else
                                [p.grad is not None and bool(torch.any(p.grad != 0)) for p in model.parameters()])
            except RuntimeError as exc:  # e.g. a graph the student already freed
                rec["backward_error"] = str(exc).split("\n")[0]
    else:
        try:
            rec["value"] = float(out)
        except (TypeError, ValueError):
            rec["value"] = None
    return rec


# ------------------------------------------------------------------ calling the student's code

PROBE_ERRORS = (RuntimeError, IndexError, ValueError, TypeError)
"""the exceptions of a student's function that a probe records as data (shapes, indices, dtypes): the judge
explains them; anything else (``ExerciseNotDone``, a bug of the kit) propagates"""


def f32(a: Any) -> Any:
    """``a`` (a NumPy array or nested lists) as a contiguous float32 torch tensor: a probe's input."""
    import torch

    return torch.from_numpy(np.ascontiguousarray(np.asarray(a, dtype=np.float32)))


def call_student(fn: Callable[..., Any], *args: Any, errors: tuple[type[BaseException], ...] = PROBE_ERRORS,
                 **kwargs: Any) -> tuple[Any, str | None]:
    """``(fn(*args, **kwargs), None)``, or ``(None, "ValueError: <first line>")`` when the student's code raised
    one of ``errors`` (the judge explains it); other exceptions propagate."""
    try:
        return fn(*args, **kwargs), None
    except errors as exc:
        return None, f"{type(exc).__name__}: {str(exc).splitlines()[0][:300] if str(exc) else ''}"


def unchanged(*tensors: Any) -> Callable[[], bool]:
    """Copy the probe's input ``tensors`` now; the function returned says, later, whether the student's code
    left every one of them as it was (no in-place change)."""
    import torch

    copies = [t.detach().clone() for t in tensors]
    return lambda: all(torch.equal(t.detach(), c) for t, c in zip(tensors, copies))


def as_floats(out: Any) -> list[float | None] | None:
    """What a student's ``fit`` returned, as floats (None where an element is not a number), or None when it
    is not a sequence at all."""
    import torch

    try:
        items = list(out)
    except TypeError:
        return None
    floats: list[float | None] = []
    for x in items:
        try:
            floats.append(float(x.detach() if isinstance(x, torch.Tensor) else x))
        except (TypeError, ValueError, RuntimeError):
            floats.append(None)
    return floats


def probe_loss(loss_fn: Callable[..., Any], model: Any, inputs: tuple[Any, ...], generator: Any, global_seed: int,
               errors: tuple[type[BaseException], ...] = PROBE_ERRORS) -> dict[str, Any]:
    """Run a student's loss ``loss_fn(model, *inputs, generator)`` on the check's recording ``model`` (its
    ``calls``: one record per forward), torch's global RNG seeded with ``global_seed`` (a loss that draws from
    it, not from ``generator``, changes with it): ``loss_record`` with the number of model calls, the first
    call and whether the inputs were left alone, or for one of ``errors`` an ``error`` record with the
    student's line that raised it."""
    kept = unchanged(*inputs)
    with isolated_rng(global_seed):
        try:
            out = loss_fn(model, *inputs, generator)
        except errors as exc:  # shapes, dtypes: the judge explains them
            return {"type": "error", "n_calls": len(model.calls), "error": f"{type(exc).__name__}: {first_line(exc)}",
                    "where": student_line(exc), "call": model.calls[0] if model.calls else None,
                    "inputs_unchanged": kept()}
    n_calls = len(model.calls)
    return {**loss_record(out, model), "n_calls": n_calls, "call": model.calls[0] if model.calls else None,
            "inputs_unchanged": kept()}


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


@contextlib.contextmanager
def isolated_rng(seed: int):
    """Run a probe with torch's global RNG forked and seeded (``probe_seed(seed)``): a stray ``torch.randn`` in
    the student's code is reproducible, and the caller's RNG state is left untouched."""
    import torch

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(probe_seed(seed))
        yield


def seeded_parameters(module: Any, seed: int, std: float) -> None:
    """Set every parameter of a probe's small network ``module`` to N(0, std^2) draws of numpy's generator seeded
    with ``probe_seed(seed)``, in ``parameters()`` order: the same weights with every torch version."""
    import torch

    rng = np.random.default_rng(probe_seed(seed))
    with torch.no_grad():
        for p in module.parameters():
            p.copy_(torch.from_numpy(rng.normal(0.0, std, size=tuple(p.shape)).astype(np.float32)))


def first_line(exc: BaseException, limit: int = 300) -> str:
    """The first line of an exception's message (at most ``limit`` characters): what a probe records of it."""
    return (str(exc).strip().splitlines() or [""])[0][:limit]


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


def warm_checks(notebook: str, demos: tuple[str, str, int, int] | None = None) -> None:
    """A checks module's ``warm()``, which the grader's zygote calls before it forks the module's children:
    collect the integration probe's demonstrations (``integration_demos(*demos)``: env id, mix, episodes,
    seed), read the stored expected data, which the helpers' own checks judge with before a stand-in
    replaces one (an isolated child cannot read the file: it keeps the zygote's copy), and on the
    instructor's grading load the stand-ins (solutions/ read before the children start)."""
    if demos is not None:
        integration_demos(*demos)
    try:
        load_expected(notebook)
    except FileNotFoundError:  # no expected data yet: the student's own helpers are used
        pass
    preload_stand_ins(notebook)


def timed_fit(fit: Callable[..., Any], policy: Any, loss_fn: Callable[..., Any], demos: Any,
              cfg: dict[str, Any]) -> tuple[Any, float]:
    """``(what fit returned, seconds)`` of an integration probe's training: ``fit(policy, loss_fn, demos,
    n_steps, batch_size=, lr=, generator=)`` (the student's ``fit`` or the kit's ``train_loop``) with the
    budget's ``n_steps``, ``batch_size`` and ``lr``, minibatches drawn from a generator seeded with its ``seed``."""
    import torch

    t0 = time.perf_counter()
    losses = fit(policy, loss_fn, demos, cfg["n_steps"], batch_size=cfg["batch_size"], lr=cfg["lr"],
                 generator=torch.Generator().manual_seed(cfg["seed"]))
    return losses, time.perf_counter() - t0


def evaluation_record(result: Any) -> dict[str, Any]:
    """An integration probe's plain data of its evaluation (an ``EvalResult``): success rate and count,
    mode and end-reason counts."""
    return {
        "success_rate": float(result.success_rate),
        "n_success": int(result.n_success),
        "modes": {str(k): int(v) for k, v in result.mode_counts.items()},
        "end_reasons": {str(k): int(v) for k, v in result.end_reasons.items()},
    }


def judge_success(data: dict[str, Any], success_min: float, policy: str, hint: str,
                  reached: str = "reaches the goal") -> None:
    """Fail unless the integration probe's trained policy (``evaluation_record`` data and its ``config``'s
    ``n_eval``) succeeded in at least ``success_min`` of the seeded episodes; ``policy`` names it."""
    rate = data["success_rate"]
    if rate < success_min:
        reasons = ", ".join(f"{k}: {v}" for k, v in data["end_reasons"].items())
        fail(f"{policy} trained with your functions {reached} in {data['n_success']} of {data['config']['n_eval']} "
             f"seeded episodes ({rate:.0%}); the threshold is {success_min:.0%}",
             expected=f"success >= {success_min:.0%}", got=f"{rate:.0%} ({reasons})", hint=hint)


def judge_recovery(rec: dict[str, Any], weights: list[float], means: list[list[float]], what: str, hint: str,
                   weight_tol: float, mean_tol: float) -> None:
    """Fail unless a sampler's samples, each given to its nearest mixture mean (``rec["weights"]``, ``rec["means"]``:
    the components' shares and centres, None for a component no sample reached), recover the mixture: every
    weight within ``weight_tol`` of ``weights``, every mean within ``mean_tol`` of ``means`` per coordinate."""
    shown = ", ".join(f"{x:.2f}" for x in weights), ", ".join(f"{x:.2f}" for x in rec["weights"])
    for j in range(len(weights)):
        if abs(rec["weights"][j] - weights[j]) > weight_tol:
            fail(f"{what}: the samples do not recover the mixture's weights",
                 expected=f"weights [{shown[0]}] (+- {weight_tol})", got=f"weights [{shown[1]}]", hint=hint)
    for j, mu in enumerate(means):
        m = rec["means"][j]
        if m is None or max(abs(a - b) for a, b in zip(m, mu)) > mean_tol:
            fail(f"{what}: the samples do not recover the mixture's means (component {j})",
                 expected=f"mean {mu} (+- {mean_tol})",
                 got="no samples there" if m is None else f"mean [{', '.join(f'{a:.3f}' for a in m)}]", hint=hint)


def recipe_budget(recipe: Any, **extra: Any) -> dict[str, Any]:
    """An integration check's budget as the plain dict its probe data carry (``config``): a ``Recipe``'s
    demonstration episodes (``n_demos``), gradient steps, batch size, learning rate, the policy's width and
    depth (``hidden``, ``depth``), seeded evaluation episodes (``n_eval``) and its first training seed
    (``seed``: data, initialisation and minibatches), with the check's own fields (``extra``: the
    demonstrator mix, the evaluation seed, the head's settings)."""
    return {"n_demos": recipe.n_demos, "n_steps": recipe.n_steps, "batch_size": recipe.batch_size, "lr": recipe.lr,
            "hidden": recipe.hidden, "depth": recipe.depth, "n_eval": recipe.n_eval, "seed": recipe.train_seeds[0],
            **extra}


def integration_probe(env_id: str, cfg: dict[str, Any], make_policy: Callable[[Any], Any], loss_fn: Callable[..., Any],
                      fit: Callable[..., Any], make_agent: Callable[[Any], Any], salted: bool = True, window: int = 50,
                      before_eval: Callable[[Any, Any], dict[str, Any]] | None = None,
                      after_eval: Callable[[Any], dict[str, Any]] | None = None) -> dict[str, Any]:
    """The probe of an integration check: train a policy with the student's functions on seeded expert
    demonstrations and evaluate it on seeded episodes, all under ``isolated_rng(cfg["seed"])``.

    ``cfg`` is the budget (``recipe_budget``, with ``mix`` and ``eval_seed``); ``make_policy(demos)`` builds the
    head with the student's plug-ins, ``fit(policy, loss_fn, demos, ...)`` trains it (``timed_fit``: the
    student's ``fit`` or the kit's ``train_loop``) and ``make_agent(policy)`` acts with it. The evaluation
    seed is ``probe_seed(eval_seed)`` when ``salted`` (the instructor's salt moves it), else ``eval_seed``
    itself. ``before_eval(policy, demos)`` and ``after_eval(result)`` add the check's own measurements (an
    ``after_eval`` keeps the trajectories). The data: ``config``, ``n_transitions``, ``final_loss`` (the mean
    of the last ``window`` losses, None without any), those measurements, ``evaluation_record`` and the
    seconds of training and in all."""
    from course_il.evaluate import evaluate

    with isolated_rng(cfg["seed"]):
        t0 = time.perf_counter()
        demos = integration_demos(env_id, cfg["mix"], cfg["n_demos"], cfg["seed"])  # collected once per process
        policy = make_policy(demos)
        out, t_train = timed_fit(fit, policy, loss_fn, demos, cfg)
        losses = as_floats(out)
        measured = before_eval(policy, demos) if before_eval is not None else {}
        result = evaluate(env_id, make_agent(policy), n_episodes=cfg["n_eval"],
                          seed=probe_seed(cfg["eval_seed"]) if salted else cfg["eval_seed"],
                          **({"keep_trajectories": True} if after_eval is not None else {}))
        return {
            "config": dict(cfg),
            "n_transitions": len(demos),
            "final_loss": float(np.mean([x for x in losses[-window:] if x is not None])) if losses else None,
            **measured,
            **evaluation_record(result),
            **(after_eval(result) if after_eval is not None else {}),
            "seconds_training": t_train,
            "seconds_total": time.perf_counter() - t0,
        }


def run_integration(check: Check, fns: tuple[Callable[..., Any], ...], notebook: str, success_min: float,
                    detail: Callable[[dict[str, Any]], str]) -> dict[str, Any]:
    """An integration check in the notebook: run it (``run_in_process``, quietly), then print one line,
    ``check_<name>: passed: success 85% (threshold 80%), <detail(data)>, 12.3 s``, and the stand-ins' note."""
    data = run_in_process(check, fns, notebook, quiet=True)
    print(f"check_{check.name}: passed: success {data['success_rate']:.0%} (threshold {success_min:.0%}), "
          f"{detail(data)}, {data['seconds_total']:.1f} s")
    print_stand_ins(check, data)
    return data


def front_end(checks: dict[str, Check], name: str, notebook: str, doc: str, success_min: float | None = None,
              detail: Callable[[dict[str, Any]], str] | None = None,
              report: Callable[[dict[str, Any]], str] | None = None) -> Callable[..., None]:
    """The notebook's ``check_<name>(<its functions>, hidden=False)``: ``run_in_process`` of ``checks[name]``
    (looked up when it runs, so the stand-ins ``install_stand_ins`` put in the dict are used); ``doc`` is its
    docstring. With ``detail`` or ``report`` it is an integration check's, ``check_<name>(<its functions>)``:
    ``run_integration`` with its threshold ``success_min`` and the line's ``detail``, or (``report``) the line
    ``check_<name>: passed: <report(data)>`` and the stand-ins' note."""
    import inspect

    positional = inspect.Parameter.POSITIONAL_OR_KEYWORD
    params = [inspect.Parameter(f, positional) for f in checks[name].functions]
    if detail is None and report is None:
        params.append(inspect.Parameter("hidden", positional, default=False))
    signature = inspect.Signature(params, return_annotation=None)

    def check(*args: Any, **kwargs: Any) -> None:
        bound = signature.bind(*args, **kwargs)  # a TypeError names a missing or extra argument
        bound.apply_defaults()
        fns = tuple(bound.arguments[f] for f in checks[name].functions)
        if report is not None:
            data = run_in_process(checks[name], fns, notebook, quiet=True)
            print(f"check_{name}: passed: {report(data)}")
            print_stand_ins(checks[name], data)
        elif detail is not None:
            run_integration(checks[name], fns, notebook, success_min, detail)
        else:
            run_in_process(checks[name], fns, notebook, bound.arguments["hidden"])

    check.__name__ = check.__qualname__ = f"check_{name}"
    check.__doc__ = doc
    check.__signature__ = signature  # type: ignore[attr-defined]
    return check


# ------------------------------------------------------------------ expected data


def expected_path(notebook: str, directory: Path | None = None) -> Path:
    return (directory or EXPECTED_DIR) / f"{notebook}.json"


_EXPECTED_CACHE: dict[Path, tuple[tuple[int, int], dict[str, Any]]] = {}


def load_expected(notebook: str, directory: Path | None = None) -> dict[str, Any]:
    """``{check name: {case: probe data of the solution}}`` for a notebook, from ``autograder/expected``.

    Read once per state of the file (its mtime and size). A file that can no longer be read (the
    instructor's isolated child, which cannot see ``autograder/expected``) gives the copy read before,
    if any: the stand-ins' self-checks (``own_check_problem``) judge on the stored cases there too.
    """
    path = expected_path(notebook, directory)
    try:
        st = path.stat()
    except OSError:
        if path in _EXPECTED_CACHE:
            return _EXPECTED_CACHE[path][1]
        raise FileNotFoundError(
            f"no expected data for notebook {notebook} at {path}: the instructor generates it with "
            "`course-il assign` (it ships with the course_il package)"
        ) from None
    key = (st.st_mtime_ns, st.st_size)
    cached = _EXPECTED_CACHE.get(path)
    if cached is not None and cached[0] == key:
        return copy.deepcopy(cached[1])
    with path.open(encoding="utf-8") as f:
        data = json.load(f)
    checks = data.get("checks", data)
    _EXPECTED_CACHE[path] = (key, checks)
    return copy.deepcopy(checks)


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


# ------------------------------------------------------------------ stand-ins


class StandInRefused(RuntimeError):
    """A stand-in was called while no check grades another exercise with it."""


_ACTIVE_STAND_INS: dict[str, int] = {}  # notebook function -> how many probes run with its stand-in now
_VERDICTS: dict[int, tuple[Callable[..., Any], Any, int, str | None]] = {}  # id(fn) -> (fn, code, salt, problem)


def stand_in(name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    """``fn`` (the reference solution's ``name``) guarded as the grader's stand-in for it.

    A stand-in behaves as the exercise contract says, so a check of a *later*
    exercise that calls ``name`` does not inherit the student's mistake there.
    It runs only while a probe uses it in place of a student's function that
    failed its own check (``install_stand_ins``); anywhere else, and so in the
    check of ``name`` itself, it raises ``StandInRefused``.
    """

    @functools.wraps(fn)
    def guarded(*args: Any, **kwargs: Any) -> Any:
        if not _ACTIVE_STAND_INS.get(name):
            raise StandInRefused(f"the grader's stand-in for `{name}` runs only while another exercise is "
                                 f"graded with it: write `{name}` yourself")
        return fn(*args, **kwargs)

    guarded.__stand_in_for__ = name  # type: ignore[attr-defined]
    return guarded


SOLUTIONS_ENV = "COURSE_IL_SOLUTIONS"
"""the variable that names the folder of reference notebooks the stand-ins come from"""
_REFERENCE_STAND_INS: dict[tuple[str, str], tuple[dict[str, Callable[..., Any]], str | None]] = {}


def solutions_dir() -> Path | None:
    """The folder of reference notebooks (``solutions/``) the stand-ins are loaded from, or None.

    ``$COURSE_IL_SOLUTIONS`` when set (``course-il grade --reference`` sets it), else the ``solutions/``
    folder beside this package (an instructor's clone of the kit). A student's release has neither: there
    a check uses the student's own helper and says so.
    """
    import os

    given = os.environ.get(SOLUTIONS_ENV, "").strip()
    folder = Path(given) if given else Path(__file__).resolve().parent.parent / "solutions"
    return folder if folder.is_dir() else None


def preload_stand_ins(notebook: str) -> None:
    """Load the stand-ins of ``notebook`` now, on the instructor's path (``$COURSE_IL_SOLUTIONS`` set, as
    ``course-il grade --reference`` does): a checks module's ``warm()`` calls it in the grader's zygote, whose
    isolated children cannot read ``solutions/``. Elsewhere a child loads them itself, only when one of the
    student's helpers fails its check."""
    import os

    if os.environ.get(SOLUTIONS_ENV, "").strip():
        reference_stand_ins(notebook)


def _refile(code: Any, filename: str) -> Any:
    """``code`` and the code objects nested in it, with ``co_filename`` set to ``filename``."""
    import types

    consts = tuple(_refile(c, filename) if isinstance(c, types.CodeType) else c for c in code.co_consts)
    return code.replace(co_filename=filename, co_consts=consts)


def reference_stand_ins(notebook: str) -> tuple[dict[str, Callable[..., Any]], str | None]:
    """(the stand-ins for the exercise functions of ``notebook``, why there are none), loaded once per process
    (a checks module's ``warm()`` loads them in the grader's zygote, before an isolated child that cannot
    read ``solutions/`` is forked).

    The stand-ins are the reference solution's own functions, from
    ``solutions_dir()/<notebook>.ipynb``: the kit holds no second copy of an
    answer (a student's install carries none). Each is guarded by
    :func:`stand_in`, and its code is refiled under ``<the grader's stand-in for
    NAME>``, so a traceback through it shows no solution line and is never taken
    for the student's own cell (both notebooks' cells share their file names);
    the loader's source lines are taken out of ``linecache`` again. Without a
    solutions folder, or when it cannot be loaded, the dict is empty and the
    reason says why.
    """
    import linecache

    folder = solutions_dir()
    key = (notebook, str(folder))
    if key in _REFERENCE_STAND_INS:
        return _REFERENCE_STAND_INS[key]
    if folder is None:
        result: tuple[dict[str, Callable[..., Any]], str | None] = (
            {}, "there are no reference solutions here to stand in (your instructor's grading has them)")
    elif not (folder / f"{notebook}.ipynb").is_file():
        result = {}, f"there is no {folder / (notebook + '.ipynb')} to stand in for it"
    else:
        from course_il.exercises import load

        before = dict(linecache.cache)
        try:
            with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()), \
                    contextlib.redirect_stderr(io.StringIO()):
                warnings.simplefilter("ignore")
                loaded = load(folder / f"{notebook}.ipynb")
            fns = {}
            for n, fn in loaded.items():
                fn.__code__ = _refile(fn.__code__, f"<the grader's stand-in for {n}>")
                fns[n] = stand_in(n, fn)
            result = fns, None
        except Exception as exc:  # a broken reference must not break the student's grade: their own is used
            result = {}, f"the reference {folder / (notebook + '.ipynb')} did not load ({type(exc).__name__}: {exc})"
        finally:  # the student's cells keep their lines; the solution's are not left readable
            for filename in [f for f in linecache.cache if f not in before or linecache.cache[f] is not before[f]]:
                del linecache.cache[filename]
            linecache.cache.update({f: v for f, v in before.items() if f not in linecache.cache})
    _REFERENCE_STAND_INS[key] = result
    return result


@contextlib.contextmanager
def standing_in(names: list[str] | tuple[str, ...]):
    """Let the stand-ins for ``names`` run inside this block (what a probe with stand-ins does)."""
    for n in names:
        _ACTIVE_STAND_INS[n] = _ACTIVE_STAND_INS.get(n, 0) + 1
    try:
        yield
    finally:
        for n in names:
            _ACTIVE_STAND_INS[n] -= 1


def own_check_problem(check: Check, fns: tuple[Callable[..., Any], ...], notebook: str) -> str | None:
    """Why the student's ``fns`` fail ``check`` (every case, on the stored inputs), in a few words, or None.

    None also when the verdict cannot be had: no stored expected data for the check
    here (then the student's own function is used, as before stand-ins existed).
    Runs silently (stdout, stderr and warnings swallowed); remembered per function
    object and probe salt, so the visible and hidden probes of a later exercise
    judge an earlier one once.
    """
    from course_il.exercises import is_stub

    if any(is_stub(fn) for fn in fns):
        return "is not written yet"
    fn = fns[0]
    salt = probe_salt()
    seen = _VERDICTS.get(id(fn))
    if seen is not None and seen[0] is fn and seen[1] is getattr(fn, "__code__", None) and seen[2] == salt:
        return seen[3]
    problem: str | None = None
    case = check.cases[0]
    try:
        with salted(0), warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()), \
                contextlib.redirect_stderr(io.StringIO()):
            warnings.simplefilter("ignore")
            for case in check.cases:
                expected = expected_for(notebook, check.name, case) if check.uses_expected else None
                data = check.probe(*fns, hidden=case == "hidden")
                validate_expected(check, notebook, case, data, expected)
                check.judge(data, expected, case == "hidden")
    except ExpectedDataError:
        problem = None
    except AssertionError:
        problem = "fails its own check" + (" (its hidden cases)" if case == "hidden" else "")
    except Exception as exc:  # the student's code raised in its own check
        problem = f"raises {type(exc).__name__} in its own check"
    if len(_VERDICTS) > 256:
        _VERDICTS.clear()
    _VERDICTS[id(fn)] = (fn, getattr(fn, "__code__", None), salt, problem)
    return problem


def _names(names: list[str]) -> str:
    shown = [f"`{n}`" for n in names]
    return shown[0] if len(shown) == 1 else ", ".join(shown[:-1]) + " and " + shown[-1]


def stand_in_note(check: Check, replaced: list[dict[str, Any]], passed: bool = False) -> str:
    """The one line that says which of the student's functions failed their own checks, and what this check
    ran instead: a correct stand-in (``"stand_in": True``), or the student's own (no reference here);
    ``passed``: said under a passing check."""
    integrates = len(check.functions) > 1 or any(r["name"] in check.functions for r in replaced)
    graded = "this integration check" if integrates else f"`{check.functions[0]}`"
    swapped = [r for r in replaced if r.get("stand_in", True)]
    kept = [r for r in replaced if not r.get("stand_in", True)]
    parts = [f"`{r['name']}` {r['why']}" for r in replaced]
    said = []
    if swapped:
        said.append(f"{graded} was graded with a correct stand-in for {'it' if len(swapped) == 1 and not kept else _names([r['name'] for r in swapped])}")
    if kept:
        own = _names([r["name"] for r in kept])
        them = "it" if len(kept) == 1 else "them"
        said.append(f"{graded if not swapped else 'it'} {'passed' if passed else 'ran'} with your own {own}: "
                    f"{kept[0].get('reason') or 'there is no stand-in for ' + them}"
                    + ("" if passed else f", so {'its' if len(kept) == 1 else 'their'} mistake may be what fails "
                                         f"here; fix {them} first"))
    return f"note: {'; '.join(parts)}; " + "; ".join(said)


def install_stand_ins(checks: dict[str, Check], notebook: str, uses: dict[str, tuple[str, ...]]) -> None:
    """Make each check ``name`` of ``uses`` grade with stand-ins for the earlier exercises it lists.

    ``uses[name]`` names, dependencies first, the checks of the notebook functions
    the check's probe may reach besides its own: the ones its functions call
    (``q_sample`` inside ``diffusion_loss``: found in their module globals, the
    notebook's namespace) and, for an integration check, its own functions too
    (a check that judges two functions together, 03's ``discretize`` with
    ``undiscretize``, replaces both). Before the
    probe runs, each of them that the student wrote is judged by its own check
    (``own_check_problem``, all cases, stored inputs); one that fails is replaced,
    for this probe only, by the reference solution's function
    (``reference_stand_ins``): passed in its place, and bound under its name in
    the namespace, which is restored afterwards. Where there is no reference
    (a student's own copy of the kit) the student's function stays, and the
    note says so. The probe's data say which failed (``"stand_ins"``, a list of
    ``{name, why, stand_in, reason}``); the judge appends one line about them to
    a failure, and fails an integration check none of whose own functions passed
    when all of them were replaced (nothing of the student's is left to
    integrate). ``checks`` is updated in place.
    """
    for name, names in uses.items():
        original = checks[name]
        missing = [n for n in names if n not in checks]
        if missing:
            raise KeyError(f"check {name!r}: no check named {', '.join(missing)} to judge them by")
        checks[name] = _with_stand_ins(original, tuple(names), checks, notebook)


def _with_stand_ins(check: Check, names: tuple[str, ...], checks: dict[str, Check], notebook: str) -> Check:
    import dataclasses

    inner_probe, inner_judge = check.probe, check.judge

    def probe(*fns: Callable[..., Any], hidden: bool = False) -> dict[str, Any]:
        args = list(fns)
        namespaces = list({id(g): g for g in (getattr(f, "__globals__", None) for f in fns) if g is not None}.values())
        replaced: list[dict[str, Any]] = []
        for n in names:
            if n in check.functions:
                student = args[check.functions.index(n)]
            else:
                student = next((g[n] for g in namespaces if callable(g.get(n))), None)
            if student is None or getattr(student, "__stand_in_for__", None):
                continue
            own = checks[n]
            helpers = tuple(student if m == n else next((g.get(m) for g in namespaces if callable(g.get(m))), None)
                            for m in own.functions)
            if any(h is None for h in helpers):
                continue
            problem = own_check_problem(own, helpers, notebook)
            if problem is not None:  # every function that check judges together is replaced together
                replaced.append({"name": n, "why": problem, "functions": list(own.functions)})
        stand_ins, reason = reference_stand_ins(notebook) if replaced else ({}, None)
        swaps: list[tuple[dict[str, Any], str, Any]] = []
        swapped: list[str] = []
        for r in replaced:
            r["stand_in"] = all(m in stand_ins for m in r["functions"])
            if not r["stand_in"]:
                r["reason"] = reason or "there is no stand-in for it"
                continue
            for m in r["functions"]:
                swapped.append(m)
                if m in check.functions:
                    args[check.functions.index(m)] = stand_ins[m]
                for g in namespaces:
                    if m in g:
                        swaps.append((g, m, g[m]))
                        g[m] = stand_ins[m]
        try:
            with standing_in(swapped):
                data = inner_probe(*args, hidden=hidden)
        finally:
            for g, n, value in reversed(swaps):
                g[n] = value
        return {**data, "stand_ins": replaced}

    def judge(data: dict[str, Any], expected: dict[str, Any] | None, hidden: bool = False) -> None:
        replaced = data.get("stand_ins") or []
        own = {k: v for k, v in data.items() if k != "stand_ins"}
        ref = {k: v for k, v in expected.items() if k != "stand_ins"} if isinstance(expected, dict) else expected
        mine = [n for n in check.functions if n in names]
        if mine and all(any(r["name"] == n and r.get("stand_in", True) for r in replaced) for n in mine):
            fail(f"none of {_names(mine)} passes its own check, so this integration check has none of your "
                 "code left to train with", expected="at least one of them passing its own check",
                 got="; ".join(f"`{r['name']}` {r['why']}" for r in replaced),
                 hint="fix them first: their check cells say what is wrong")
        if not replaced:
            inner_judge(own, ref, hidden)
            return
        try:
            inner_judge(own, ref, hidden)
        except AssertionError as exc:
            raise AssertionError(f"{exc}\n{stand_in_note(check, replaced)}") from None

    return dataclasses.replace(check, probe=probe, judge=judge, stand_ins=names)


# ------------------------------------------------------------------ what a notebook shows


def _grader_dirs() -> tuple[str, ...]:
    import course_il

    dirs = {str(Path(__file__).resolve().parent), str(Path(course_il.__file__).resolve().parent),
            sys.prefix, sys.base_prefix, sys.exec_prefix}
    return tuple(d.rstrip("/") + "/" for d in dirs if d)


def is_student_frame(filename: str) -> bool:
    """True for a frame of code the student wrote: a notebook cell (Jupyter's or the loader's ``<cell ...>``),
    not the grader, the kit, the Python installation or its packages (torch, numpy)."""
    if filename.startswith("<cell "):
        return True
    if filename.startswith("<"):  # <frozen ...>, <string>, <stdin>
        return filename.startswith("<ipython-input-")
    try:
        path = str(Path(filename).resolve())
    except (OSError, RuntimeError):
        path = filename
    return not path.startswith(_grader_dirs())


def _cell_name(filename: str) -> str:
    """``Cell In[12]`` for the file name IPython compiled a cell under (as its own tracebacks say), else the name."""
    try:
        from IPython import get_ipython

        count = get_ipython().compile._filename_map[filename]  # type: ignore[union-attr]
        return f"Cell In[{count}]"
    except Exception:
        return f'File "{filename}"'


def student_frames(exc: BaseException) -> list[str]:
    """The student's frames of ``exc``'s traceback: ``Cell In[12], line 5, in q_sample`` and the code of that line."""
    import traceback

    lines = []
    for f in traceback.extract_tb(exc.__traceback__):
        if is_student_frame(f.filename):
            lines.append(f"  {_cell_name(f.filename)}, line {f.lineno}, in {f.name}")
            if f.line:
                lines.append(f"    {f.line.strip()}")
    return lines


def student_line(exc: BaseException) -> str | None:
    """``line 5 of your cell: `x_t = ...``` for the innermost frame of the student's code in ``exc``, or None."""
    import traceback

    frames = [f for f in traceback.extract_tb(exc.__traceback__) if is_student_frame(f.filename)]
    if not frames:
        return None
    f = frames[-1]
    code = f" `{f.line.strip()}`" if f.line else ""
    return f"line {f.lineno} of `{f.name}`:{code}"


def _brief(exc: BaseException, student_code: bool) -> None:
    """Make IPython show ``exc`` in a few lines: the message, and for an exception raised by the student's code
    that code's frames; none of the grader's (nbgrader still sees the cell fail)."""
    if hasattr(exc, "_render_traceback_"):  # ExerciseNotDone and the like already say it in one line
        return
    if student_code:
        lines = ["Your code raised an exception while the check ran (most recent call last):",
                 *student_frames(exc), f"{type(exc).__name__}: {exc}"]
    else:
        lines = [f"{type(exc).__name__}: {exc}"]
    try:
        exc._render_traceback_ = lambda: lines  # type: ignore[attr-defined]
    except (AttributeError, TypeError):  # an exception class with __slots__: the usual traceback then
        pass


def in_terminal(text: str, notebook: str, functions: tuple[str, ...] | list[str]) -> str:
    """``text`` as a terminal or a web page shows it: the notebook's "write it in the exercise cell above"
    (``ExerciseNotDone``) becomes where to write it, by notebook file and function."""
    if "exercise cell" not in text or "above" not in text:
        return text
    import re

    named = re.findall(r"`([A-Za-z_]\w*)`", text.split(" not implemented")[0])
    functions = named or list(functions)
    defs = " and ".join(f"`def {f}(`" for f in functions)
    one = len(functions) == 1
    where = (f"write {'it' if one else 'them'} in {notebook}.ipynb, in the exercise cell{'' if one else 's'} "
             f"that define{'s' if one else ''} {defs}, save the notebook and grade it again")
    return text.replace("write it in the exercise cell above", where).replace(
        "write them in their exercise cells above", where)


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
    whatever the student's function raised; in IPython each shows as its message
    (and the student's own frames), without the grader's traceback, and the cell
    still fails, so nbgrader gives it no points. While the check runs, whatever is written to
    ``sys.stderr`` (tqdm bars, logging) goes to ``sys.stdout`` instead and
    warnings are ignored: nbgrader gives 0 points to a test cell with any output
    on stderr, ``course-il grade`` does not, and both must reach the same verdict.
    A check with stand-ins (``install_stand_ins``) prints which of the student's
    functions it replaced (a ``quiet`` one leaves that to its caller: ``print_stand_ins``).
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
    _VERDICTS.clear()  # a kernel's functions change between check cells: judge the helpers afresh
    with warnings.catch_warnings(), contextlib.redirect_stderr(sys.stdout):
        warnings.simplefilter("ignore")
        try:
            data = check.probe(*functions, hidden=hidden)
        except Exception as exc:
            _brief(exc, student_code=True)
            raise
        validate_expected(check, notebook, case, data, expected)
        try:
            check.judge(data, expected, hidden)
        except AssertionError as exc:
            _brief(exc, student_code=False)
            raise
    if not quiet:
        print(f"check_{check.name}: all {case} checks passed")
        print_stand_ins(check, data)
    return data


def print_stand_ins(check: Check, data: dict[str, Any]) -> None:
    """Print the line that says which of the student's functions a passed check replaced (if any): a quiet
    check (an integration check that prints its own result) calls it after its own line."""
    if isinstance(data, dict) and data.get("stand_ins"):
        print(stand_in_note(check, data["stand_ins"], passed=True))
