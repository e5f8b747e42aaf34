"""Checks of notebook 03 (discretized autoregressive policies).

Exercises: ``discretize`` + ``undiscretize`` (one exercise: the bins and their
centres), ``ar_log_prob`` (teacher forcing), ``ar_sample`` (one dimension at a
time, each sampled bin fed back), and the integration of all four in the kit's
autoregressive head.

Each ``check_<name>(...)`` runs a probe (calls the student's functions on inputs
chosen here and returns plain data) and a judge (raises ``AssertionError`` with
what was expected, what came back and a hint); see ``autograder/core.py``.

The judges need no solution code. The bins are compared with the stored
reference data (``autograder/expected/03_autoregressive.json``) and with closed
forms rebuilt in the judge from the case's seed (bin ``i`` of a dimension is
``[low + i w, low + (i + 1) w)`` with ``w = (high - low) / n_bins``, its centre
``low + (i + 1/2) w``). The autoregressive checks use a *known joint model*: a
table ``P(b | s)`` over all ``N^D`` bin combinations for a few discrete states,
whose conditional logits ``logits_fn(obs, prev_bins)`` are its marginals
(``log sum`` over the later dimensions) plus arbitrary offsets. The judge
rebuilds the table in NumPy and compares ``ar_log_prob`` with ``log P`` by
enumerating every combination (brute force, no chain rule), its gradient with
the closed form ``onehot(b) - P``, and ``ar_sample``'s counts with ``P`` by a
seeded chi-square test.

Chi-square tests: ``ALPHA_TOTAL = 1e-3`` is the probability that a *correct*
sampler is rejected by one run of ``check_ar_sample`` (Bonferroni: each of the
check's tests runs at ``ALPHA_TOTAL / number of tests``). The inputs are
seeded, so a given implementation gets the same verdict every time.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from autograder.core import (Check, allclose, fail, front_end, install_stand_ins, integration_probe, isolated_rng,
                             judge_success, plain, probe_seed, recipe_budget, require_expected, type_name, unchanged,
                             warm_checks)
from course_il.recipe import Recipe

NOTEBOOK = "03_autoregressive"
ALPHA_TOTAL = 1e-3



def _tensor_record(out: Any) -> dict[str, Any]:
    """type, shape, dtype and values (up to 4096 numbers) of whatever came back."""
    rec: dict[str, Any] = {"type": type_name(out)}
    if isinstance(out, torch.Tensor):
        rec.update(shape=list(out.shape), dtype=str(out.dtype).replace("torch.", ""),
                   requires_grad=bool(out.requires_grad))
        flat = out.detach().reshape(-1)
        if flat.numel() <= 4096:
            rec["values"] = plain(flat.double() if flat.is_floating_point() else flat.long())
        else:
            rec["values"] = None
    return rec


def _dtype_is_long(rec: dict[str, Any]) -> bool:
    return rec.get("dtype") == "int64"


def _shape_problem(fn: str, rec: dict[str, Any], shape: tuple[int, ...], what: str) -> None:
    if rec["type"] != "torch.Tensor":
        fail(f"{fn} must return a torch tensor ({what})", expected=f"torch.Tensor of shape {shape}",
             got=rec["type"], hint="stay in torch: no .tolist(), .numpy() or Python loops that build lists")
    if tuple(rec["shape"]) != shape:
        fail(f"{fn} returned a tensor of the wrong shape ({what})", expected=f"shape {shape}",
             got=f"shape {tuple(rec['shape'])}",
             hint="keep the batch dimension first and one column per action dimension; avoid .squeeze() and .reshape(-1)")


# ====================================================================== discretize / undiscretize

# case -> B (random in-bound rows), per-dimension bounds, n_bins, seed. The bounds differ per
# dimension so that using one dimension's bounds for all is caught; n_bins 1 and 2 are edge cases.
# ``edges``: the rows after the six special ones sit exactly on every inner bin edge low + i w (i = 1..N-1;
# bounds and widths are powers of two, so the edges and (act - low) / w are exact in float32): the contract
# puts such a value into bin i, the upper one, as floor and torch.bucketize(..., right=True) do.
_DISC_CASES: dict[str, dict[str, dict[str, Any]]] = {
    "visible": {
        "main": {"B": 40, "low": [-1.0, -2.0, 0.0], "high": [1.0, 2.0, 5.0], "n_bins": 7, "seed": 11},
        "one_bin": {"B": 6, "low": [-1.0, 0.0], "high": [1.0, 3.0], "n_bins": 1, "seed": 12},
        "two_bins": {"B": 8, "low": [-1.0, -4.0], "high": [1.0, 4.0], "n_bins": 2, "seed": 13},
        "on_edges": {"B": 10, "low": [-2.0, 0.0, -1.0], "high": [2.0, 1.0, 3.0], "n_bins": 8, "seed": 14,
                     "edges": True},
    },
    "hidden": {
        "main": {"B": 50, "low": [-3.0, 0.5], "high": [2.0, 1.5], "n_bins": 11, "seed": 21},
        "one_bin": {"B": 5, "low": [-2.0], "high": [2.0], "n_bins": 1, "seed": 22},
        "two_bins": {"B": 7, "low": [-1.0, 0.0, -0.5], "high": [1.0, 2.0, 0.5], "n_bins": 2, "seed": 23},
        "many_bins": {"B": 60, "low": [-1.0, -1.0], "high": [1.0, 1.0], "n_bins": 41, "seed": 24},
        "on_edges": {"B": 8, "low": [-4.0, 0.5], "high": [4.0, 1.5], "n_bins": 16, "seed": 25, "edges": True},
    },
}


def _disc_inputs(case: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``act (B + 6 [+ N - 1], D)`` float32 (random rows at least 1 % of a bin from any edge, then the rows
    low, high, below low, above high, far below, far above, and with ``edges`` the N - 1 rows exactly on the
    inner bin edges), ``low``, ``high`` (D,), ``bins (B, D)``."""
    rng = np.random.default_rng(probe_seed(case["seed"]))
    low = np.asarray(case["low"], dtype=np.float32)
    high = np.asarray(case["high"], dtype=np.float32)
    n = case["n_bins"]
    d = len(low)
    width = (high.astype(np.float64) - low) / n
    rows = []
    while len(rows) < case["B"]:
        a = (low + rng.uniform(0.0, 1.0, size=d) * (high - low)).astype(np.float32)
        frac = (a.astype(np.float64) - low) / width
        if np.all(np.abs(frac - np.round(frac)) > 0.01):  # no value near a bin edge: float rounding cannot matter
            rows.append(a)
    span = high - low
    special = [low, high, low - 0.3 * span, high + 0.3 * span, low - 123.45 * span, high + 123.45 * span]
    if case.get("edges"):
        special += [low.astype(np.float64) + i * width for i in range(1, n)]  # exact: dyadic bounds and widths
    act = np.vstack(rows + [np.asarray(s, dtype=np.float32) for s in special]).astype(np.float32)
    bins = rng.integers(0, n, size=(case["B"], d))
    return act, low, high, bins


def _probe_disc_once(discretize: Callable[..., Any], undiscretize: Callable[..., Any], case: dict[str, Any]) -> dict[str, Any]:
    act_np, low_np, high_np, bins_np = _disc_inputs(case)
    n = case["n_bins"]
    act, low, high = torch.from_numpy(act_np), torch.from_numpy(low_np), torch.from_numpy(high_np)
    bins = torch.from_numpy(bins_np).long()
    kept = unchanged(act, low, high, bins)
    rec: dict[str, Any] = {"n_bins": n, "shape_act": list(act.shape), "shape_bins": list(bins.shape)}
    out = discretize(act, low, high, n)
    rec["discretize"] = _tensor_record(out)
    centres = undiscretize(bins, low, high, n)
    rec["undiscretize"] = _tensor_record(centres)
    # round trips: in-bound values -> bins -> centres; every bin -> centre -> bin
    inside = act[: case["B"]]
    try:
        back = undiscretize(discretize(inside, low, high, n), low, high, n)
        rec["round_trip_values"] = _tensor_record(back)
        every = torch.arange(n).reshape(-1, 1).repeat(1, len(low_np)).long()  # (n, D): all bins
        rec["round_trip_bins"] = _tensor_record(discretize(undiscretize(every, low, high, n), low, high, n))
    except Exception as exc:  # a shape or dtype problem; the judge reports the first cause it finds
        rec["round_trip_error"] = f"{type(exc).__name__}: {exc}"
    rec["inputs_unchanged"] = kept()
    return rec


def probe_discretize(discretize: Callable[..., Any], undiscretize: Callable[..., Any], hidden: bool = False) -> dict[str, Any]:
    """Calls both functions on the seeded cases of ``_DISC_CASES`` (and chains them for the round trips)."""
    case = "hidden" if hidden else "visible"
    with isolated_rng(0):
        return {name: _probe_disc_once(discretize, undiscretize, c) for name, c in _DISC_CASES[case].items()}


def _candidate_bins(act: np.ndarray, low: np.ndarray, high: np.ndarray, n: int) -> dict[str, np.ndarray]:
    """Closed forms of the right bins and of typical mistakes (float64), keyed by diagnosis."""
    a, lo, hi = act.astype(np.float64), low.astype(np.float64), high.astype(np.float64)
    pos = (a - lo) / (hi - lo) * n  # bin coordinate: bin i is [i, i + 1)
    clip = lambda x, top=n - 1: np.clip(x, 0, top)  # noqa: E731
    first = (a - lo[0]) / (hi[0] - lo[0]) * n
    out = {
        "right": clip(np.floor(pos)),
        "no_clamp": np.floor(pos),
        "clamp_to_n": clip(np.floor(pos), n),
        "round": clip(np.round(pos)),
        "round_no_clamp": np.round(pos),
        "plus_one": clip(np.floor(pos) + 1),
        "plus_one_no_clamp": np.floor(pos) + 1,
        "first_dim_bounds": clip(np.floor(first)),
        "edge_to_lower": clip(np.ceil(pos) - 1),
    }
    if n > 1:
        out["n_minus_one_widths"] = clip(np.floor(pos * (n - 1) / n))
        out["linspace_nearest"] = clip(np.round(pos * (n - 1) / n))
    return out


_DISC_DIAGNOSES = {
    "no_clamp": ("values beyond the bounds get bin numbers outside 0..n_bins-1: no clamping",
                 "clamp the indices: bins.clamp(0, n_bins - 1); values at and beyond the bounds go to the edge bins"),
    "round_no_clamp": ("round instead of floor, and no clamping",
                       "a value belongs to the bin whose interval [edge_i, edge_i+1) contains it: torch.floor, "
                       "then clamp(0, n_bins - 1)"),
    "clamp_to_n": ("values at or beyond `high` get bin n_bins: you clamp to n_bins instead of n_bins - 1",
                   "bins are numbered 0..n_bins-1: clamp(0, n_bins - 1) puts `high` itself into the last bin"),
    "round": ("round instead of floor: values in the upper half of a bin get the next bin's number",
              "bin i covers [low + i*w, low + (i+1)*w): take torch.floor((act - low) / w), not torch.round"),
    "plus_one": ("off-by-one bin edges: your bin numbers are one too high (as with torch.bucketize on all "
                 "n_bins + 1 edges, including `low`)",
                 "floor((act - low) / w) is already 0 for the first bin; if you use bucketize, pass only the "
                 "n_bins - 1 interior edges"),
    "plus_one_no_clamp": ("off-by-one bin edges: your bin numbers are one too high, and not clamped",
                          "floor((act - low) / w) is already 0 for the first bin, then clamp(0, n_bins - 1)"),
    "n_minus_one_widths": ("off-by-one bin edges: you divide the range into n_bins - 1 widths",
                           "there are n_bins bins, hence n_bins + 1 edges: the width is (high - low) / n_bins"),
    "linspace_nearest": ("off-by-one bin edges: you snap to the nearest of n_bins points from low to high (linspace), "
                         "so the edge bins are half as wide",
                         "bins have equal widths w = (high - low) / n_bins; the index is floor((act - low) / w)"),
    "edge_to_lower": ("a value exactly on an inner bin edge low + i*w goes to bin i - 1 (the lower one); bin i is "
                      "[low + i*w, low + (i+1)*w), closed on the left, so the edge belongs to bin i",
                      "floor((act - low) / w) puts an edge value into the upper bin; torch.bucketize needs "
                      "right=True for that (its default, right=False, gives the lower bin), and ceil(...) - 1 is "
                      "not the same as floor"),
    "first_dim_bounds": ("every dimension was binned with the bounds of the first dimension",
                         "low and high have one entry per action dimension (shape (D,)): let them broadcast over the batch"),
}


def _candidate_centres(bins: np.ndarray, low: np.ndarray, high: np.ndarray, n: int) -> dict[str, np.ndarray]:
    b, lo, hi = bins.astype(np.float64), low.astype(np.float64), high.astype(np.float64)
    w = (hi - lo) / n
    out = {
        "right": lo + (b + 0.5) * w,
        "left_edges": lo + b * w,
        "right_edges": lo + (b + 1.0) * w,
        "first_dim_bounds": lo[0] + (b + 0.5) * w[0],
    }
    if n > 1:
        out["linspace"] = lo + b * (hi - lo) / (n - 1)
    return out


_CENTRE_DIAGNOSES = {
    "left_edges": ("centres shifted by half a bin: you return the left edges low + bins * w",
                   "the centre of bin i is low + (i + 0.5) * w with w = (high - low) / n_bins"),
    "right_edges": ("centres shifted by half a bin: you return the right edges low + (bins + 1) * w",
                    "the centre of bin i is low + (i + 0.5) * w with w = (high - low) / n_bins"),
    "linspace": ("the centres are torch.linspace(low, high, n_bins): the edge bins' centres sit on the bounds",
                 "bins have width w = (high - low) / n_bins, and bin i's centre is low + (i + 0.5) * w"),
    "first_dim_bounds": ("every dimension was mapped back with the bounds of the first dimension",
                         "low and high have one entry per action dimension (shape (D,)): let them broadcast"),
}


def _matches(got: np.ndarray, cand: np.ndarray, exact: bool) -> bool:
    if got.shape != cand.shape or not np.all(np.isfinite(cand)):
        return False
    return bool(np.array_equal(got, cand)) if exact else bool(np.allclose(got, cand, rtol=1e-5, atol=1e-5))


def _judge_disc_case(name: str, rec: dict[str, Any], exp: dict[str, Any], case: dict[str, Any]) -> None:
    act, low, high, bins = _disc_inputs(case)
    n, (b_act, d) = case["n_bins"], act.shape
    where = f"n_bins={n}, D={d} ({name} case)"
    # ---- discretize: values, then dtype
    out = rec["discretize"]
    _shape_problem("discretize", out, (b_act, d), where)
    if out.get("values") is None:
        fail(f"discretize returned no readable values ({where})", expected="a long tensor of bin indices",
             got=out["dtype"], hint="return torch.floor(...).clamp(...).long()")
    got = np.asarray(out["values"], dtype=np.float64).reshape(b_act, d)
    right = np.asarray(exp["discretize"]["values"], dtype=np.float64).reshape(b_act, d)
    if not np.array_equal(got, right):
        cands = _candidate_bins(act, low, high, n)
        # the rows act == low and act == high are left out of the diagnosis: there float32 rounding of
        # (act - low) / w decides between bins n-1 and n for an unclamped formula
        rows = np.r_[0:case["B"], case["B"] + 2:b_act]
        for key, (problem, hint) in _DISC_DIAGNOSES.items():
            if key in cands and not _matches(right[rows], cands[key][rows], exact=True) \
                    and _matches(got[rows], cands[key][rows], exact=True):
                _fail_diff(f"discretize: {problem} ({where})", got, right, act, "bin", hint=hint)
        if np.any(got < 0) or np.any(got > n - 1):
            fail(f"discretize returned bin numbers outside 0..{n - 1} ({where}): no clamping?",
                 expected=f"indices in 0..{n - 1}", got=f"min {got.min():g}, max {got.max():g}",
                 hint="values at and beyond the bounds go to the edge bins: clamp(0, n_bins - 1)")
        rows = np.nonzero(np.any(got != right, axis=1))[0]
        special = [r - case["B"] for r in rows if r >= case["B"]]
        if special and all(s >= 6 for s in special):
            _fail_diff(f"discretize puts values exactly on an inner bin edge into the wrong bin ({where})", got, right,
                       act, "bin", hint="bin i is [low + i*w, low + (i+1)*w): a value on the edge low + i*w is in "
                                        "bin i, as floor((act - low) / w) gives")
        if special and len(special) == len(rows) and all(s < 6 for s in special):
            labels = ["act == low", "act == high", "below low", "above high", "far below low", "far above high"]
            _fail_diff(f"discretize is right inside the bounds but not at or beyond them ({where}): "
                       f"{', '.join(labels[s] for s in special)}", got, right, act, "bin",
                       hint="the edge bins take everything at and beyond the bounds: clamp(0, n_bins - 1) after the floor")
        _fail_diff(f"discretize gives the wrong bins ({where})", got, right, act, "bin",
                   hint="w = (high - low) / n_bins per dimension; bin = floor((act - low) / w), clamped to 0..n_bins-1")
    if not _dtype_is_long(out):
        fail(f"discretize must return integer bin indices of dtype long (torch.int64) ({where})",
             expected="dtype int64", got=f"dtype {out['dtype']}",
             hint="finish with .long(): indices are used to index tensors and as class labels, which need int64")
    # ---- undiscretize
    cen = rec["undiscretize"]
    _shape_problem("undiscretize", cen, tuple(bins.shape), where)
    if cen["dtype"] not in ("float32", "float64"):
        fail(f"undiscretize must return floating-point bin centres ({where})", expected="dtype float32",
             got=f"dtype {cen['dtype']}", hint="compute low + (bins + 0.5) * w in floating point (bins.float())")
    got_c = np.asarray(cen["values"], dtype=np.float64).reshape(bins.shape)
    cands = _candidate_centres(bins, low, high, n)
    if not _matches(got_c, cands["right"], exact=False):
        for key, (problem, hint) in _CENTRE_DIAGNOSES.items():
            if key in cands and not _matches(cands["right"], cands[key], exact=False) and _matches(got_c, cands[key], exact=False):
                _fail_diff(f"undiscretize: {problem} ({where})", got_c, cands["right"], bins, "centre", hint=hint)
        _fail_diff(f"undiscretize gives the wrong bin centres ({where})", got_c, cands["right"], bins, "centre",
                   hint="the centre of bin i is low + (i + 0.5) * (high - low) / n_bins, per dimension")
    # ---- round trips
    if "round_trip_error" in rec:
        fail(f"undiscretize(discretize(act)) raised an error ({where})", expected="the two functions chain",
             got=rec["round_trip_error"], hint="discretize's output (long, (B, D)) must be valid input of undiscretize")
    inside = act[: case["B"]].astype(np.float64)
    back = np.asarray(rec["round_trip_values"]["values"], dtype=np.float64).reshape(inside.shape)
    half = 0.5 * (high.astype(np.float64) - low) / n
    err = np.abs(back - inside) / half
    if not np.all(err <= 1.0 + 1e-4):
        fail(f"the round trip undiscretize(discretize(act)) moves values by more than half a bin ({where})",
             expected="|centre - act| <= w / 2", got=f"up to {err.max():.3g} half-bins",
             hint="the centre of the bin that contains a value is at most half a bin width away from it")
    rt_bins = np.asarray(rec["round_trip_bins"]["values"], dtype=np.float64).reshape(n, d)
    every = np.repeat(np.arange(n).reshape(-1, 1), d, axis=1)
    if not np.array_equal(rt_bins, every):
        fail(f"discretize(undiscretize(bins)) does not give back the bins ({where})", expected=every[:, 0].tolist(),
             got=rt_bins[:, 0].tolist(), hint="each centre lies inside its own bin: the two functions must agree on the edges")
    if not rec["inputs_unchanged"]:
        fail(f"discretize or undiscretize changed its inputs in place ({where})", expected="inputs unchanged",
             got="modified", hint="avoid in-place operations such as act -= low or bins.add_(...)")


def _fail_diff(problem: str, got: np.ndarray, right: np.ndarray, inputs: np.ndarray, what: str, hint: str) -> None:
    expected_line, got_line = _first_diff(got, right, inputs, what)
    fail(problem, expected=expected_line, got=got_line, hint=hint)


def _first_diff(got: np.ndarray, right: np.ndarray, inputs: np.ndarray, what: str) -> tuple[str, str]:
    """(expected, got) lines for the first element that differs."""
    diff = np.argwhere(~np.isclose(got, right, rtol=1e-5, atol=1e-5))
    if diff.size == 0:
        return "(no difference)", "(no difference)"
    r, c = (int(x) for x in diff[0])
    return (f"{what} {right[r, c]:.6g} for input {inputs[r, c]:.6g} (row {r}, dim {c})",
            f"{what} {got[r, c]:.6g}; {len(np.unique(diff[:, 0]))} of {got.shape[0]} rows differ")


def judge_discretize(data: dict[str, Any], expected: dict[str, Any] | None, hidden: bool = False) -> None:
    """Verdict on ``probe_discretize`` data; ``expected`` is the reference solution's probe data."""
    require_expected(expected, "judge_discretize")
    cases = _DISC_CASES["hidden" if hidden else "visible"]
    for name in cases:  # main first: its message is the most telling
        _judge_disc_case(name, data[name], expected[name], cases[name])


# ====================================================================== the known joint model


class JointModel:
    """A known conditional model over ``D`` binned dimensions for ``C`` discrete states.

    ``theta (C, N**D)``: the joint ``P(b | s = c) = softmax(theta[c])`` over every bin
    combination. ``logits(obs, prev_bins)`` gives dimension ``d = prev_bins.shape[1]``'s
    logits ``log sum_{b_>d} P(prev, b_d, b_>d | c) + offset[c, d]``, so its softmax is the
    exact conditional ``P(b_d | s, b_<d)``. ``obs (B, C + 1)``: a one-hot of the state and a
    constant 1. Every call is recorded (``calls``: the ``prev_bins`` it got).

    The same model, in NumPy, is what the judges compare with.
    """

    def __init__(self, spec: dict[str, Any], requires_grad: bool = False):
        self.C, self.N, self.D = spec["C"], spec["N"], spec["D"]
        theta, self.offsets = joint_tables(spec)
        self.theta = torch.tensor(theta, dtype=torch.float32, requires_grad=requires_grad)
        self.calls: list[torch.Tensor] = []

    def obs(self, states: np.ndarray) -> torch.Tensor:
        o = np.zeros((len(states), self.C + 1), dtype=np.float32)
        o[np.arange(len(states)), states] = 1.0
        o[:, -1] = 1.0
        return torch.from_numpy(o)

    def logits(self, obs: torch.Tensor, prev_bins: torch.Tensor) -> torch.Tensor:
        if not isinstance(prev_bins, torch.Tensor):
            raise TypeError(f"logits_fn(obs, prev_bins): prev_bins must be a torch tensor of the earlier bins "
                            f"(B, d), got {type_name(prev_bins)}; for the first dimension pass an empty (B, 0) "
                            "long tensor")
        if prev_bins.dtype != torch.long:
            raise TypeError(f"logits_fn(obs, prev_bins): prev_bins must be long bin indices, got {prev_bins.dtype}")
        if not isinstance(obs, torch.Tensor) or obs.ndim != 2 or obs.shape[1] != self.C + 1:
            raise ValueError(f"logits_fn(obs, prev_bins): obs must be the (B, {self.C + 1}) tensor you were given")
        b = obs.shape[0]
        if prev_bins.ndim != 2 or prev_bins.shape[0] != b or prev_bins.shape[1] >= self.D:
            raise ValueError(f"logits_fn(obs, prev_bins): prev_bins must have shape (B, d) = ({b}, d) with "
                             f"0 <= d < {self.D} (the bins of the dimensions before d), got {tuple(prev_bins.shape)}")
        if prev_bins.numel() and (prev_bins.min() < 0 or prev_bins.max() >= self.N):
            raise ValueError(f"logits_fn(obs, prev_bins): bin indices must be in 0..{self.N - 1}")
        self.calls.append(prev_bins.detach().clone())
        d = prev_bins.shape[1]
        state = obs[:, : self.C].argmax(dim=1)  # (B,)
        joint = torch.softmax(self.theta, dim=-1).reshape((self.C,) + (self.N,) * self.D)[state]  # (B, N, ..., N)
        rows = torch.arange(b)
        for j in range(d):
            joint = joint[rows, prev_bins[:, j]]  # fixes dimension j: (B, N, ..., N) with one N fewer
        marginal = joint.reshape(b, self.N, -1).sum(dim=-1)  # (B, N)
        return torch.log(marginal) + torch.as_tensor(self.offsets, dtype=torch.float32)[state, d].unsqueeze(1)


def joint_tables(spec: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """``theta (C, N**D)`` and ``offsets (C, D)`` of a model spec, from its NumPy seed.

    theta favours a "diagonal" per state (``b_d = b_0 + shift_c mod N`` for every d), so the
    dimensions are strongly correlated while each marginal stays broad.
    """
    c, n, d = spec["C"], spec["N"], spec["D"]
    rng = np.random.default_rng(spec["seed"])
    combos = np.array(list(itertools.product(range(n), repeat=d)))  # (N**D, D), row-major
    theta = rng.normal(0.0, 0.4, size=(c, n**d))
    for s in range(c):
        shift = s + 1
        on_diag = np.all(combos[:, 1:] == (combos[:, :1] + shift * np.arange(1, d)) % n, axis=1)
        theta[s] += spec.get("diag", 2.5) * on_diag
    offsets = rng.normal(0.0, 1.5, size=(c, d))
    return theta.astype(np.float32).astype(np.float64), offsets.astype(np.float32).astype(np.float64)


def _np_joint(spec: dict[str, Any]) -> np.ndarray:
    """P(b | c) as an array (C, N**D), row-major over (b_0, ..., b_{D-1})."""
    theta, _ = joint_tables(spec)
    theta = theta - theta.max(axis=1, keepdims=True)
    p = np.exp(theta)
    return p / p.sum(axis=1, keepdims=True)


def _np_logits(spec: dict[str, Any], states: np.ndarray, prev: np.ndarray) -> np.ndarray:
    """The model's logits (B, N) for dimension prev.shape[1], in NumPy."""
    c, n, d = spec["C"], spec["N"], spec["D"]
    _, offsets = joint_tables(spec)
    joint = _np_joint(spec).reshape((c,) + (n,) * d)[states]
    k = prev.shape[1]
    rows = np.arange(len(states))
    for j in range(k):
        joint = joint[rows, prev[:, j]]
    marg = joint.reshape(len(states), n, -1).sum(axis=-1)
    return np.log(marg) + offsets[states, k][:, None]


def _log_softmax(x: np.ndarray, axis: int) -> np.ndarray:
    m = x.max(axis=axis, keepdims=True)
    return x - m - np.log(np.exp(x - m).sum(axis=axis, keepdims=True))


def _flat_index(bins: np.ndarray, n: int) -> np.ndarray:
    d = bins.shape[1]
    return (bins * (n ** np.arange(d - 1, -1, -1))).sum(axis=1)


def _greedy(spec: dict[str, Any], states: np.ndarray) -> np.ndarray:
    prev = np.zeros((len(states), 0), dtype=np.int64)
    for _ in range(spec["D"]):
        prev = np.concatenate([prev, _np_logits(spec, states, prev).argmax(axis=1)[:, None]], axis=1)
    return prev


def _tempered_joint(spec: dict[str, Any], temperature: float) -> np.ndarray:
    """The distribution (C, N**D) of sampling each conditional at ``temperature``."""
    c, n, d = spec["C"], spec["N"], spec["D"]
    combos = np.array(list(itertools.product(range(n), repeat=d)))
    out = np.zeros((c, n**d))
    for s in range(c):
        states = np.full(len(combos), s)
        logp = np.zeros(len(combos))
        for k in range(d):
            lp = _log_softmax(_np_logits(spec, states, combos[:, :k]) / temperature, axis=1)
            logp += lp[np.arange(len(combos)), combos[:, k]]
        out[s] = np.exp(logp)
    return out


def _prev_record(calls: list[torch.Tensor], limit: int = 12) -> list[dict[str, Any]]:
    return [{"d": int(p.shape[1]), "prev": plain(p)} for p in calls[:limit]]


# ====================================================================== ar_log_prob

_LP_CASES: dict[str, dict[str, dict[str, Any]]] = {
    "visible": {
        "main": {"C": 2, "N": 3, "D": 3, "seed": 31, "shuffle": 1},
        "one_dim": {"C": 2, "N": 4, "D": 1, "seed": 32, "shuffle": 2},
    },
    "hidden": {
        "main": {"C": 3, "N": 4, "D": 2, "seed": 41, "shuffle": 3},
        "one_dim": {"C": 1, "N": 5, "D": 1, "seed": 42, "shuffle": 4},
        "deep": {"C": 1, "N": 2, "D": 4, "seed": 43, "shuffle": 5},
    },
}


def _lp_inputs(spec: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """Every state x every bin combination, in a seeded shuffled order: states (B,), bins (B, D)."""
    combos = np.array(list(itertools.product(range(spec["N"]), repeat=spec["D"])))
    states = np.repeat(np.arange(spec["C"]), len(combos))
    bins = np.tile(combos, (spec["C"], 1))
    order = np.random.default_rng(probe_seed(spec["shuffle"])).permutation(len(states))
    return states[order], bins[order]


def _probe_lp_once(ar_log_prob: Callable[..., Any], spec: dict[str, Any]) -> dict[str, Any]:
    model = JointModel(spec, requires_grad=True)
    states, bins_np = _lp_inputs(spec)
    obs, bins = model.obs(states), torch.from_numpy(bins_np).long()
    kept = unchanged(obs, bins)
    out = ar_log_prob(model.logits, obs, bins)
    rec = _tensor_record(out)
    rec["calls"] = _prev_record(model.calls, limit=3 * spec["D"] + 2)
    rec["n_calls"] = len(model.calls)
    if isinstance(out, torch.Tensor) and out.requires_grad and out.numel() > 0:
        try:
            out.sum().backward()
            rec["grad"] = None if model.theta.grad is None else plain(model.theta.grad)
        except RuntimeError as exc:
            rec["backward_error"] = str(exc).split("\n")[0]
    rec["inputs_unchanged"] = kept()
    return rec


def probe_ar_log_prob(ar_log_prob: Callable[..., Any], hidden: bool = False) -> dict[str, Any]:
    """Calls ``ar_log_prob`` with the known joint model's ``logits_fn`` on every bin combination."""
    case = "hidden" if hidden else "visible"
    with isolated_rng(0):
        return {name: _probe_lp_once(ar_log_prob, spec) for name, spec in _LP_CASES[case].items()}


def _lp_candidates(spec: dict[str, Any], states: np.ndarray, bins: np.ndarray) -> dict[str, np.ndarray]:
    """Brute force (the joint table itself) and typical mistakes, (B,) each."""
    n, d = spec["N"], spec["D"]
    rows = np.arange(len(states))
    right = np.log(_np_joint(spec)[states, _flat_index(bins, n)])
    per_dim = {"batch_axis": [], "raw_logits": [], "zeros": [], "greedy": []}
    greedy = _greedy(spec, states)
    for k in range(d):
        logits = _np_logits(spec, states, bins[:, :k])
        per_dim["batch_axis"].append(_log_softmax(logits, axis=0)[rows, bins[:, k]])
        per_dim["raw_logits"].append(logits[rows, bins[:, k]])
        per_dim["zeros"].append(_log_softmax(_np_logits(spec, states, np.zeros_like(bins[:, :k])), 1)[rows, bins[:, k]])
        per_dim["greedy"].append(_log_softmax(_np_logits(spec, states, greedy[:, :k]), 1)[rows, bins[:, k]])
    cands = {"right": right, **{k: np.sum(v, axis=0) for k, v in per_dim.items()}}
    correct_dims = np.stack([_log_softmax(_np_logits(spec, states, bins[:, :k]), 1)[rows, bins[:, k]] for k in range(d)])
    cands["mean_over_dims"] = correct_dims.mean(axis=0)
    cands["probabilities"] = np.exp(correct_dims).prod(axis=0)
    cands["negative"] = -right
    return cands


_LP_DIAGNOSES = {
    "batch_axis": ("log-softmax over the batch axis: you normalised each bin's logits across the samples",
                   "normalise over the bins of each sample: torch.log_softmax(logits, dim=-1)"),
    "raw_logits": ("you added up raw logits: they are not log-probabilities until normalised",
                   "use torch.log_softmax(logits, dim=-1) and pick the entry of the true bin"),
    "zeros": ("teacher forcing with the wrong earlier bins: dimension d's logits were computed with zeros for the "
              "earlier bins", "pass the true earlier bins: logits_fn(obs, bins[:, :d])"),
    "greedy": ("teacher forcing with predicted bins: dimension d's logits were computed from your own argmax "
               "predictions of the earlier dimensions", "pass the true earlier bins: logits_fn(obs, bins[:, :d])"),
    "mean_over_dims": ("you averaged the per-dimension log-probabilities; the chain rule multiplies the conditionals, "
                       "so their logs add up", "sum the D log-probabilities (one per dimension)"),
    "probabilities": ("you return probabilities, not log-probabilities",
                      "add log_softmax(...) entries; do not exponentiate"),
    "negative": ("you return the negative log-likelihood; ar_log_prob returns log pi(a | s) itself",
                 "drop the minus sign: the training loss is -ar_log_prob(...).mean(), outside this function"),
}


def _judge_lp_case(name: str, rec: dict[str, Any], spec: dict[str, Any]) -> None:
    states, bins = _lp_inputs(spec)
    b, d, n = len(states), spec["D"], spec["N"]
    where = f"B={b}, D={d}, N={n} ({name} case)"
    if rec["type"] == "torch.Tensor" and tuple(rec["shape"]) == (b, d):
        fail(f"ar_log_prob returned one log-probability per dimension ({where})", expected=f"shape ({b},)",
             got=f"shape ({b}, {d})", hint="the log-probability of the whole action is the sum over the dimensions")
    _shape_problem("ar_log_prob", rec, (b,), where)
    # which earlier bins were given to logits_fn
    calls = rec["calls"]
    seen = {c["d"] for c in calls}
    missing = [k for k in range(d) if k not in seen]
    if missing:
        fail(f"ar_log_prob never asked logits_fn for dimension {missing[0]} ({where})",
             expected=f"calls logits_fn(obs, bins[:, :d]) for d = 0..{d - 1}",
             got=f"calls with prev_bins of widths {sorted(seen)}",
             hint="loop over the dimensions: for d in range(bins.shape[1]): logits = logits_fn(obs, bins[:, :d])")
    greedy = _greedy(spec, states)
    for c in calls:
        k = c["d"]
        prev = np.asarray(c["prev"], dtype=np.int64).reshape(b, k)
        if np.array_equal(prev, bins[:, :k]):
            continue
        if np.all(prev == 0):
            fail(f"teacher forcing with the wrong earlier bins: logits_fn got zeros as the bins before dimension {k} "
                 f"({where})", expected="prev_bins = bins[:, :d], the true earlier bins", got="zeros",
                 hint="teacher forcing conditions each dimension on the demonstrated earlier bins: logits_fn(obs, bins[:, :d])")
        if np.array_equal(prev, greedy[:, :k]):
            fail(f"teacher forcing with predicted bins: logits_fn got your own argmax predictions as the bins before "
                 f"dimension {k} ({where})", expected="prev_bins = bins[:, :d], the true earlier bins",
                 got="the argmax of the earlier dimensions' logits",
                 hint="in training, condition on the demonstrated bins (teacher forcing): logits_fn(obs, bins[:, :d])")
        fail(f"teacher forcing with the wrong earlier bins: logits_fn got other bins than bins[:, :{k}] ({where})",
             expected="prev_bins = bins[:, :d]", got=f"first row {prev[0].tolist()} instead of {bins[0, :k].tolist()}",
             hint="pass the true earlier bins: logits_fn(obs, bins[:, :d])")
    # the values: brute force over every bin combination
    got = np.asarray(rec["values"], dtype=np.float64)
    cands = _lp_candidates(spec, states, bins)
    right = cands["right"]
    if not np.allclose(got, right, rtol=1e-4, atol=1e-4):
        for key, (problem, hint) in _LP_DIAGNOSES.items():
            if key in cands and not np.allclose(cands[key], right, rtol=1e-4, atol=1e-4) \
                    and np.allclose(got, cands[key], rtol=1e-4, atol=1e-4):
                fail(f"ar_log_prob: {problem} ({where})", expected=f"log P(b | s) = {right[0]:.5g} for row 0",
                     got=f"{got[0]:.5g}", hint=hint)
        total = np.log(np.exp(got.reshape(-1)).sum()) if np.all(np.isfinite(got)) else float("nan")
        fail(f"ar_log_prob differs from the log-probabilities of the known joint model ({where})",
             expected=f"log P(b | s) = {right[0]:.5g} for row 0 (every combination: exp sums to 1 per state)",
             got=f"{got[0]:.5g} (exp over all {b} rows sums to {math.exp(total) if np.isfinite(total) else float('nan'):.4g}, "
                 f"expected {spec['C']})",
             hint="sum over d of log_softmax(logits_fn(obs, bins[:, :d]), dim=-1) at the true bin bins[:, d]")
    if rec["dtype"] not in ("float32", "float64"):
        fail(f"ar_log_prob must return floats ({where})", expected="float32", got=rec["dtype"], hint="no casting to int")
    # the gradient reaches the model: d/dtheta of sum_rows log P = sum_rows (onehot(b) - P)
    if rec.get("grad") is None:
        fail(f"ar_log_prob is not connected to the model's parameters ({where})",
             expected="a result on the autograd graph of logits_fn's output",
             got=f"requires_grad={rec['requires_grad']}" + (f" ({rec['backward_error']})" if rec.get("backward_error") else ""),
             hint="stay in torch: no .detach(), .item(), .numpy() or torch.tensor(...) of the log-probabilities")
    p = _np_joint(spec)
    grad = np.zeros_like(p)
    np.add.at(grad, (states, _flat_index(bins, n)), 1.0)
    grad -= p * np.bincount(states, minlength=spec["C"])[:, None]
    if not allclose(rec["grad"], grad, rtol=1e-3, atol=1e-4):
        fail(f"the gradient of ar_log_prob with respect to the model's parameters is wrong ({where})",
             expected="d/dtheta sum_b log P(b | s) = onehot(b) - P(. | s)", got="a different gradient",
             hint="is part of the computation detached, or the gather index not the true bin?")
    if not rec["inputs_unchanged"]:
        fail(f"ar_log_prob changed obs or bins in place ({where})", expected="inputs unchanged", got="modified",
             hint="avoid in-place operations on the inputs")


def judge_ar_log_prob(data: dict[str, Any], expected: dict[str, Any] | None = None, hidden: bool = False) -> None:
    """Verdict on ``probe_ar_log_prob`` data, against the known joint model rebuilt from its seed."""
    for name, spec in _LP_CASES["hidden" if hidden else "visible"].items():
        _judge_lp_case(name, data[name], spec)


# ====================================================================== ar_sample

# M samples per state. A correct sampler passes each chi-square test with probability 1 - alpha.
_SAMPLE_CASES: dict[str, dict[str, Any]] = {
    "visible": {"model": {"C": 2, "N": 3, "D": 2, "seed": 51, "diag": 2.0}, "M": 2500, "temperature": 0.5,
                "gen_seeds": (7, 8, 9), "small_t": 1e-3},
    "hidden": {"model": {"C": 2, "N": 3, "D": 3, "seed": 61, "diag": 2.5}, "M": 3000, "temperature": 0.6,
               "gen_seeds": (17, 18, 19), "small_t": 1e-3},
}


def _sample_states(case: dict[str, Any]) -> np.ndarray:
    return np.repeat(np.arange(case["model"]["C"]), case["M"])


def _run_sampler(ar_sample: Callable[..., Any], case: dict[str, Any], states: np.ndarray, global_seed: int,
                 **kwargs: Any) -> dict[str, Any]:
    model = JointModel(case["model"])
    obs = model.obs(states)
    torch.manual_seed(probe_seed(global_seed))
    try:
        with torch.no_grad():
            out = ar_sample(model.logits, obs, case["model"]["D"], **kwargs)
    except Exception as exc:  # recorded: the judge names the sub-case (e.g. temperature 0) that broke
        return {"error": f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"}
    rec = _tensor_record(out)
    rec["values"] = None  # too many; counts and a prefix instead
    b, d = len(states), case["model"]["D"]
    if isinstance(out, torch.Tensor) and tuple(out.shape) == (b, d):
        bins = out.detach().long()
        ok = bool(bins.min() >= 0 and bins.max() < case["model"]["N"])
        rec["in_range"] = ok
        rec["prefix"] = plain(bins[::max(1, b // 48)][:48])
        if ok:
            n = case["model"]["N"]
            flat = _flat_index(bins.numpy(), n)
            counts = np.zeros((case["model"]["C"], n**d), dtype=np.int64)
            np.add.at(counts, (states, flat), 1)
            rec["counts"] = plain(counts)
        # feeding back: was each call given the bins that were returned for the earlier dimensions?
        fed = []
        for p in model.calls:
            k = p.shape[1]
            fed.append({"d": int(k), "matches_output": bool(p.shape[0] == b and torch.equal(p, bins[:, :k])),
                        "all_zero": bool(p.numel() == 0 or torch.all(p == 0))})
        rec["calls"] = fed
    rec["n_calls"] = len(model.calls)
    return rec


def probe_ar_sample(ar_sample: Callable[..., Any], hidden: bool = False) -> dict[str, Any]:
    """Samples the known joint model at temperature 1, a lower temperature and 0, with seeded generators."""
    case = _SAMPLE_CASES["hidden" if hidden else "visible"]
    states = _sample_states(case)
    s1, s2, s3 = case["gen_seeds"]
    gen = lambda s: torch.Generator().manual_seed(probe_seed(s))  # noqa: E731
    few = np.arange(case["model"]["C"]).repeat(8)
    with isolated_rng(0):
        return {
            "main": _run_sampler(ar_sample, case, states, 100, generator=gen(s1)),
            "tempered": _run_sampler(ar_sample, case, states, 101, generator=gen(s2), temperature=case["temperature"]),
            "repeat": _run_sampler(ar_sample, case, states, 102, generator=gen(s1)),
            "other_seed": _run_sampler(ar_sample, case, states, 103, generator=gen(s3)),
            "zero_t": _run_sampler(ar_sample, case, few, 104, generator=gen(s1), temperature=0.0),
            "small_t": _run_sampler(ar_sample, case, few, 105, generator=gen(s1), temperature=case["small_t"]),
            "no_generator": _run_sampler(ar_sample, case, few, 106),
        }


def chi2_sf(x: float, df: int) -> float:
    """P(X >= x) for X ~ chi-square(df): the regularised upper incomplete gamma Q(df/2, x/2)."""
    return float(torch.special.gammaincc(torch.tensor(df / 2.0, dtype=torch.float64),
                                         torch.tensor(x / 2.0, dtype=torch.float64)))


def chi2_test(counts: np.ndarray, probs: np.ndarray) -> tuple[float, float]:
    """Pearson's statistic and p-value of ``counts`` against ``probs`` (cells with expected count < 1e-9 pooled away)."""
    counts = np.asarray(counts, dtype=np.float64)
    expected = probs * counts.sum()
    keep = expected > 1e-9
    if np.any(counts[~keep] > 0):
        return float("inf"), 0.0
    stat = float(np.sum((counts[keep] - expected[keep]) ** 2 / expected[keep]))
    return stat, chi2_sf(stat, int(keep.sum()) - 1)


def _marginal_product(p: np.ndarray, n: int, d: int) -> np.ndarray:
    """Per state, the product of the D marginals of p (C, N**D): what independent sampling gives."""
    out = []
    for row in p:
        t = row.reshape((n,) * d)
        margs = [t.sum(axis=tuple(j for j in range(d) if j != k)) for k in range(d)]
        prod = margs[0]
        for m in margs[1:]:
            prod = np.multiply.outer(prod, m)
        out.append(prod.reshape(-1))
    return np.array(out)


def _first_dim_repeated(spec: dict[str, Any]) -> np.ndarray:
    """Sampling every dimension from the first call's logits: D independent draws of b_0's law."""
    c, n, d = spec["C"], spec["N"], spec["D"]
    out = []
    for s in range(c):
        p0 = np.exp(_log_softmax(_np_logits(spec, np.array([s]), np.zeros((1, 0), dtype=np.int64))[0], 0))
        prod = p0
        for _ in range(d - 1):
            prod = np.multiply.outer(prod, p0)
        out.append(prod.reshape(-1))
    return np.array(out)


def judge_ar_sample(data: dict[str, Any], expected: dict[str, Any] | None = None, hidden: bool = False) -> None:
    """Verdict on ``probe_ar_sample`` data: shape and dtype, feeding back, the joint law (chi-square),
    temperature, argmax at temperature 0, the generator."""
    case = _SAMPLE_CASES["hidden" if hidden else "visible"]
    spec = case["model"]
    n, d, c, m = spec["N"], spec["D"], spec["C"], case["M"]
    b = c * m
    where = f"B={b}, n_dims={d}, N={n}"
    main = data["main"]
    if "error" in main:
        fail(f"ar_sample raised an error on the known model ({where})", expected="long bins (B, n_dims)", got=main["error"],
             hint="start from an empty (B, 0) long tensor of bins; per dimension call logits_fn(obs, bins), sample, "
                  "torch.cat the new column")
    _shape_problem("ar_sample", main, (b, d), where)
    if not _dtype_is_long(main):
        fail(f"ar_sample must return bin indices of dtype long ({where})", expected="dtype int64",
             got=f"dtype {main['dtype']}", hint="torch.multinomial and argmax already give long; keep that dtype")
    if not main["in_range"]:
        fail(f"ar_sample returned bin indices outside 0..{n - 1} ({where})", expected=f"indices in 0..{n - 1}",
             got="out-of-range indices", hint="sample one of the N bins per dimension: torch.multinomial(probs, 1)")
    # one logits_fn call per dimension, each with the bins sampled so far
    calls = main["calls"]
    widths = sorted({x["d"] for x in calls})
    if widths != list(range(d)):
        if widths == [0]:
            fail(f"ar_sample samples every dimension from the first call's logits: logits_fn was only called with "
                 f"no earlier bins ({where})", expected=f"calls with prev_bins of widths 0..{d - 1}",
                 got=f"{main['n_calls']} call(s), all with prev_bins of width 0",
                 hint="call logits_fn once per dimension d, with the d bins sampled so far, and sample that dimension "
                      "from the logits it returns")
        fail(f"ar_sample must call logits_fn once per dimension with the bins sampled so far ({where})",
             expected=f"prev_bins of widths 0..{d - 1}", got=f"widths {widths}",
             hint="for d in range(n_dims): logits = logits_fn(obs, bins) with bins of shape (B, d)")
    for x in calls:
        if not x["matches_output"]:
            zeros = " (they were zeros)" if x["all_zero"] and x["d"] > 0 else ""
            fail(f"sampling without feeding back: the earlier bins given to logits_fn for dimension {x['d']} are not "
                 f"the bins ar_sample returned{zeros} ({where})",
                 expected="logits_fn(obs, bins[:, :d]) with the bins just sampled", got="other bins",
                 hint="append each sampled column to `bins` and pass that same tensor to the next logits_fn call")
    # the joint law at temperature 1
    p = _np_joint(spec)
    n_tests = 2 * c
    alpha = ALPHA_TOTAL / n_tests
    counts = np.asarray(main["counts"], dtype=np.float64)
    for s in range(c):
        stat, pv = chi2_test(counts[s], p[s])
        if pv < alpha:
            indep = _marginal_product(p, n, d)[s]
            first = _first_dim_repeated(spec)[s]
            freq = counts[s] / counts[s].sum()
            if chi2_test(counts[s], indep)[1] >= alpha:
                problem, hint = ("the samples follow the product of the marginals: the dimensions were sampled "
                                 "independently, ignoring the earlier bins",
                                 "sample dimension d from logits_fn(obs, bins) where bins holds the d bins already sampled")
            elif chi2_test(counts[s], first)[1] >= alpha:
                problem, hint = ("every dimension was sampled from the first dimension's logits",
                                 "call logits_fn again for every dimension, with the bins sampled so far")
            else:
                problem, hint = ("the samples do not follow the model's joint distribution",
                                 "sample each dimension from softmax(logits / temperature) with "
                                 "torch.multinomial(probs, 1, generator=generator)")
            fail(f"ar_sample: {problem} (state {s}, {m} samples, {where}; chi-square p = {pv:.2g} < {alpha:.2g})",
                 expected=f"frequencies {np.round(p[s], 3).tolist()}", got=f"{np.round(freq, 3).tolist()}", hint=hint)
    # temperature
    temp = case["temperature"]
    tem = data["tempered"]
    if "error" in tem or "counts" not in tem:
        fail(f"ar_sample failed at temperature={temp} ({where})", expected="long bins (B, n_dims)",
             got=tem.get("error", "a wrong shape or dtype"), hint="divide the logits by the temperature before the softmax")
    p_t = _tempered_joint(spec, temp)
    counts_t = np.asarray(tem["counts"], dtype=np.float64)
    for s in range(c):
        stat, pv = chi2_test(counts_t[s], p_t[s])
        if pv < alpha:
            freq = counts_t[s] / counts_t[s].sum()
            if chi2_test(counts_t[s], p[s])[1] >= alpha:
                problem = ("temperature has no effect: the samples at temperature "
                           f"{temp} follow the temperature-1 distribution (temperature applied after the softmax?)")
            else:
                problem = f"the samples at temperature {temp} do not follow softmax(logits / temperature)"
            fail(f"ar_sample: {problem} (state {s}, {where}; chi-square p = {pv:.2g})",
                 expected=f"frequencies {np.round(p_t[s], 3).tolist()}", got=f"{np.round(freq, 3).tolist()}",
                 hint="scale the logits, not the probabilities: probs = torch.softmax(logits / temperature, dim=-1)")
    # temperature -> 0: the argmax, dimension by dimension (greedy decoding)
    few = np.arange(c).repeat(8)
    greedy = _greedy(spec, few)
    for key, label in (("zero_t", "temperature=0"), ("small_t", f"temperature={case['small_t']:g}")):
        rec = data[key]
        if "error" in rec:
            fail(f"ar_sample raised an error at {label} ({where})", expected="the argmax of each dimension's logits",
                 got=rec["error"], hint="at temperature 0 take logits.argmax(dim=-1) instead of sampling "
                                        "(dividing by 0 gives inf or nan); divide the logits, not the probabilities")
        got = np.asarray(rec.get("prefix") or [], dtype=np.int64)
        if got.shape != greedy.shape or not np.array_equal(got, greedy):
            fail(f"ar_sample at {label} must give the argmax of each dimension's logits, each fed back ({where})",
                 expected=f"first rows {greedy[:2].tolist()}", got=f"{got[:2].tolist() if got.size else rec.get('shape')}",
                 hint="as the temperature goes to 0, softmax(logits / T) puts all mass on the argmax; at T=0 use "
                      "logits.argmax(dim=-1, keepdim=True)")
    # the generator
    rep, other = data["repeat"], data["other_seed"]
    if "error" in rep or rep.get("prefix") != main["prefix"] or rep.get("counts") != main["counts"]:
        fail(f"two calls with generators of the same seed gave different bins ({where})",
             expected="identical bins", got="different bins",
             hint="draw every random number from the generator you are given: torch.multinomial(probs, 1, generator=generator); "
                  "torch.distributions.Categorical(...).sample() ignores it")
    if other.get("prefix") == main["prefix"]:
        fail(f"generators with different seeds gave the same bins: the generator is not used ({where})",
             expected="different bins for another seed", got="identical bins",
             hint="pass generator=generator to torch.multinomial")
    if "error" in data["no_generator"]:
        fail(f"ar_sample(logits_fn, obs, n_dims) without a generator raised an error ({where})",
             expected="generator=None uses torch's global random generator", got=data["no_generator"]["error"],
             hint="torch.multinomial(probs, 1, generator=None) is fine")


# ====================================================================== integration

INTEGRATION = recipe_budget(Recipe(name="check_03", n_demos=40, n_steps=800, batch_size=256, lr=3e-3, hidden=128, depth=2,
                                   n_eval=20, train_seeds=(0,)),  # n_steps: steps of the kit's train_loop
                            env_id="course_il/ObstacleAvoid-v0",
                            mix="many",         # left and right demonstrators, half each: two modes at every fork
                            n_bins=11,
                            order=[1, 0],       # predict the sideways velocity (which way round) first, then the forward one
                            temperature=0.5,    # acting temperature of the evaluation
                            eval_seed=900_000)  # far from the seeds the notebook uses
SUCCESS_MIN = 0.8


def warm() -> None:
    """The integration probe's demonstrations, the expected data and the stand-ins (``core.warm_checks``)."""
    warm_checks(NOTEBOOK, (INTEGRATION["env_id"], INTEGRATION["mix"], INTEGRATION["n_demos"], INTEGRATION["seed"]))


def probe_ar_integration(discretize: Callable[..., Any], undiscretize: Callable[..., Any],
                         ar_log_prob: Callable[..., Any], ar_sample: Callable[..., Any],
                         hidden: bool = False) -> dict[str, Any]:
    """Trains the kit's ``AutoregressivePolicy`` with the student's four functions on many-demonstrator
    demos (seeded, fixed budget) and evaluates it, sampling, on seeded episodes (``core.integration_probe``)."""
    from course_il.policies.autoregressive import AutoregressivePolicy, binned_agent, nll_loss
    from course_il.train import train_loop

    cfg = INTEGRATION
    return integration_probe(
        cfg["env_id"], cfg,
        lambda demos: AutoregressivePolicy.for_env(cfg["env_id"], n_bins=cfg["n_bins"], hidden=cfg["hidden"],
                                                   depth=cfg["depth"], seed=cfg["seed"], order=cfg["order"],
                                                   discretize_fn=discretize, undiscretize_fn=undiscretize,
                                                   log_prob_fn=ar_log_prob, sample_fn=ar_sample),
        nll_loss, train_loop,
        lambda policy: binned_agent(policy, seed=probe_seed(cfg["seed"]), temperature=cfg["temperature"]))


def judge_ar_integration(data: dict[str, Any], expected: dict[str, Any] | None = None, hidden: bool = False) -> None:
    """The autoregressive head trained with the student's functions drives the many-demonstrator task."""
    cfg = data["config"]
    loss = data["final_loss"]
    if loss is None or not np.isfinite(loss):
        fail(f"training the autoregressive head with your functions gave a non-finite loss ({cfg['n_steps']} steps)",
             expected="a finite negative log-likelihood", got=f"{loss}",
             hint="the unit checks above should pass first; ar_log_prob must stay finite (log_softmax, not log(softmax))")
    judge_success(data, SUCCESS_MIN, "the autoregressive policy", reached="succeeds",
                  hint="the reference solution passes with this budget; check the unit exercises' hints")


# ====================================================================== stand-ins
# Where the integration check's student function fails its own check, it runs with the reference solution's
# instead (autograder.core.install_stand_ins, from solutions/: the instructor's grading), so one mistake costs
# one exercise; without solutions/ it runs the student's own and says so.

USES: dict[str, tuple[str, ...]] = {"ar_integration": ("discretize", "ar_log_prob", "ar_sample")}
"""which earlier exercises' checks each check may run with a stand-in for (``discretize``'s judges both
``discretize`` and ``undiscretize``)"""

# ====================================================================== registry

CHECKS: dict[str, Check] = {
    "discretize": Check("discretize", ("discretize", "undiscretize"), probe_discretize, judge_discretize, points=3),
    "ar_log_prob": Check("ar_log_prob", ("ar_log_prob",), probe_ar_log_prob, judge_ar_log_prob, uses_expected=False,
                         points=4),
    "ar_sample": Check("ar_sample", ("ar_sample",), probe_ar_sample, judge_ar_sample, uses_expected=False, points=4),
    "ar_integration": Check("ar_integration", ("discretize", "undiscretize", "ar_log_prob", "ar_sample"),
                            probe_ar_integration, judge_ar_integration, cases=("visible",), uses_expected=False,
                            points=3, measured=12.0),
}
install_stand_ins(CHECKS, NOTEBOOK, USES)


# ====================================================================== the notebook's front ends

check_discretize = front_end(CHECKS, "discretize", NOTEBOOK,
    "Check ``discretize(act, low, high, n_bins) -> long (B, D)`` and ``undiscretize(bins, low, high, n_bins)``.")
check_ar_log_prob = front_end(CHECKS, "ar_log_prob", NOTEBOOK,
    "Check ``ar_log_prob(logits_fn, obs (B, O), bins (B, D)) -> (B,)`` (teacher forcing).")
check_ar_sample = front_end(CHECKS, "ar_sample", NOTEBOOK,
    "Check ``ar_sample(logits_fn, obs, n_dims, generator=None, temperature=1.0) -> long (B, n_dims)``.")
check_ar_integration = front_end(CHECKS, "ar_integration", NOTEBOOK,
    "Train the kit's autoregressive head with the student's four functions; require the success threshold.",
    SUCCESS_MIN, lambda data: f"modes {data['modes']}")
