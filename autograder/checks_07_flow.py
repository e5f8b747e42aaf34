"""Checks of notebook 07's flow-matching exercises: ``flow_matching_loss`` and ``flow_sample``.

Each ``check_<name>(...)`` runs a probe (calls the student's functions on inputs
chosen here and returns plain data) and a judge (raises ``AssertionError`` with
what was expected, what came back and a hint); see ``autograder.core``. They sit
beside ``autograder.checks_07`` (the chunks and the executor of the same
notebook) so that each module stays one concept.

**The loss** is checked with the check's own recording velocity model. The
contract fixes the draws (``a0 = torch.randn(act.shape, generator=generator)``
first, then ``tau = torch.rand((B,), generator=generator)``), so the probe draws
them again from a fresh generator with the same seed, and the judge rebuilds
the path ``a_tau = tau a + (1 - tau) a0`` and the loss
``mean_b sum_(other dims) (v - (a - a0))^2`` from them in NumPy (float64). Before
that, properties that do not depend on the draw order: the noise that the
``a_tau`` given to the model carries, recovered with the ``tau`` it was given,
is standard normal, and the value is the squared error of the model's output
against ``a - a0`` for that noise. Wrong paths (reversed, variance-preserving,
``tau`` per element or broadcast along the wrong axis) are named by comparing
``a_tau`` with each of them on the reproduced draws.

**The sampler is checked without any training**, by the exact velocity field
of a known Gaussian mixture. Data ``a ~ sum_k w_k N(mu_k, s^2 I)``, source
``a0 ~ N(0, I)`` independent of it, path ``a_tau = tau a + (1 - tau) a0``. The
marginal velocity that flow matching learns is the conditional expectation of
the target, ``v*(x, tau) = E[a - a0 | a_tau = x]``. Given the component ``k``,
``(a - a0, a_tau)`` is jointly Gaussian:

* ``E[a_tau | k] = tau mu_k`` and ``Var[a_tau | k] = V = tau^2 s^2 + (1 - tau)^2`` (per dimension);
* ``E[a - a0 | k] = mu_k`` and ``Cov[a - a0, a_tau | k] = tau s^2 - (1 - tau)``;

so ``E[a - a0 | a_tau = x, k] = mu_k + (tau s^2 - (1 - tau)) / V (x - tau mu_k)``
(Gaussian conditioning), and over the components, weighted by their posterior
responsibilities ``r_k(x) ∝ w_k N(x; tau mu_k, V I)``,

    v*(x, tau) = sum_k r_k(x) [mu_k + (tau s^2 - (1 - tau)) / V (x - tau mu_k)].

(At ``tau = 0`` it is ``E[a] - x``: from pure noise, head for the data's mean.)
The ODE ``dx/dtau = v*(x, tau)`` carries ``N(0, I)`` at ``tau = 0`` exactly onto the
mixture at ``tau = 1``, so Euler steps with many steps recover its weights,
means and spread (a seeded statistical test), and with a few steps the result
must equal, sample by sample, the judge's own Euler integration of the same
field in NumPy from the same starting noise (``Euler`` here is the numerical
reference of the check, on one known field, in float64). The mixture is shifted
by ``obs[:, :D]``, so the sampler must hand ``obs`` to the model row by row. The
field records the times it is called at, which show the loop's schedule directly.
``tests/checks/test_checks_07_flow.py`` checks the field against a Monte Carlo estimate
of ``E[a - a0 | a_tau]``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from torch import nn

from autograder.core import (Check, PROBE_ERRORS, allclose, close, f32, fail, first_line, front_end, isolated_rng,
                             judge_recovery, plain, probe_loss, probe_seed, require_expected, seeded_parameters,
                             student_line, type_name, unchanged)

NOTEBOOK = "07_pusht"


def _tau_record(tau: Any, B: int) -> dict[str, Any]:
    """What the model was given as tau: type, shape, dtype, values (plain)."""
    rec: dict[str, Any] = {"type": type_name(tau)}
    if isinstance(tau, torch.Tensor):
        rec.update(shape=list(tau.shape), dtype=str(tau.dtype).replace("torch.", ""),
                   values=plain(tau.detach().double().reshape(-1)[: 4 * B]))
    else:
        try:
            rec["values"] = [float(tau)]
        except (TypeError, ValueError):
            rec["values"] = None
    return rec


def _tau_per_row(tau: Any, B: int) -> torch.Tensor:
    """The model's own reading of a tau it was given: one float per row (lenient, so that the judge can
    explain a wrong shape instead of the model raising)."""
    t = torch.as_tensor(tau, dtype=torch.float64).detach()
    if t.numel() == 1:
        return t.reshape(1).expand(B)
    if t.numel() % B == 0 and t.shape and t.shape[0] == B:
        return t.reshape(B, -1)[:, 0]
    return t.reshape(-1)[:1].expand(B)


# ====================================================================== flow_matching_loss


class _ProbeVelocity(nn.Module):
    """The check's own velocity model ``(obs (B, O), a_tau (B, ...), tau (B,)) -> like a_tau``, weights from
    a NumPy seed; records what it is called with and what it returned."""

    def __init__(self, obs_dim: int, act_numel: int, seed: int, hidden: int = 16):
        super().__init__()
        self.l1 = nn.Linear(obs_dim + act_numel + 1, hidden)
        self.l2 = nn.Linear(hidden, act_numel)
        seeded_parameters(self, seed, std=0.5)
        self.calls: list[dict[str, Any]] = []

    def forward(self, obs: torch.Tensor, a_tau: torch.Tensor, tau: Any) -> torch.Tensor:
        B = a_tau.shape[0]
        rec: dict[str, Any] = {"x_shape": list(a_tau.shape), "obs_shape": list(obs.shape),
                               "tau": _tau_record(tau, B), "x": plain(a_tau.detach().double().reshape(-1))}
        self.calls.append(rec)  # before the network runs: a call of the wrong shape is still on record
        t = _tau_per_row(tau, B).to(a_tau.dtype)
        out = self.l2(torch.tanh(self.l1(torch.cat([obs, a_tau.reshape(B, -1), t[:, None]], dim=-1))))
        out = out.reshape(a_tau.shape)
        rec["out"] = plain(out.detach().double().reshape(-1))
        return out


# case -> B, O, the shape of one action (D,) or a chunk (Tp, D), the model's seed. The square case (B == D) is
# where a tau of shape (B,) broadcasts along the action dimension without an error.
_LOSS_CASES: dict[str, dict[str, dict[str, Any]]] = {
    "visible": {"main": {"B": 256, "O": 3, "shape": (2,), "seed": 31},
                "chunk": {"B": 64, "O": 3, "shape": (4, 2), "seed": 32},
                "square": {"B": 3, "O": 2, "shape": (3,), "seed": 33}},
    "hidden": {"main": {"B": 240, "O": 2, "shape": (3,), "seed": 41},
               "chunk": {"B": 64, "O": 2, "shape": (3, 2), "seed": 42},
               "square": {"B": 4, "O": 3, "shape": (4,), "seed": 43},
               "long_chunk": {"B": 32, "O": 3, "shape": (8, 2), "seed": 44}},
}
GEN_SEEDS = {"visible": (1, 2), "hidden": (3, 4)}


def _loss_inputs(case: dict[str, Any]) -> tuple[torch.Tensor, torch.Tensor]:
    rng = np.random.default_rng(probe_seed(case["seed"] + 100))
    obs = f32(rng.normal(size=(case["B"], case["O"])))
    act = f32(rng.uniform(-1.0, 1.0, size=(case["B"], *case["shape"])))
    return obs, act


def _draws(shape: tuple[int, ...], gen_seed: int, noise_first: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
    """The contract's draws, again, from a fresh generator: a0 = randn(act.shape), then tau = rand((B,))
    (``noise_first=False``: the other order, for the diagnosis)."""
    g = torch.Generator().manual_seed(probe_seed(gen_seed))
    if noise_first:
        a0 = torch.randn(shape, generator=g)
        tau = torch.rand((shape[0],), generator=g)
    else:
        tau = torch.rand((shape[0],), generator=g)
        a0 = torch.randn(shape, generator=g)
    return a0, tau


def _run_loss(flow_matching_loss: Callable[..., Any], case: dict[str, Any], gen_seed: int,
              global_seed: int) -> dict[str, Any]:
    obs, act = _loss_inputs(case)
    with isolated_rng(0):
        model = _ProbeVelocity(case["O"], int(np.prod(case["shape"])), case["seed"])
    return probe_loss(flow_matching_loss, model, (obs, act), torch.Generator().manual_seed(probe_seed(gen_seed)),
                      global_seed, errors=(*PROBE_ERRORS, ZeroDivisionError))


def _reference_outputs(case: dict[str, Any], a0: torch.Tensor, tau: torch.Tensor) -> list[float]:
    """The check model's output on the contract's path for the reproduced draws (the judge's reference)."""
    obs, act = _loss_inputs(case)
    with isolated_rng(0):
        model = _ProbeVelocity(case["O"], int(np.prod(case["shape"])), case["seed"])
    t = tau.reshape((-1,) + (1,) * (act.ndim - 1))
    with torch.no_grad():
        return plain(model(obs, t * act + (1 - t) * a0, tau).double().reshape(-1))


def probe_flow_matching_loss(flow_matching_loss: Callable[..., Any], hidden: bool = False) -> dict[str, Any]:
    """Runs the loss with the check's recording model on each case; the main case again with the same
    generator seed under another global seed (must not change) and with another seed (must change)."""
    kind = "hidden" if hidden else "visible"
    seed_a, seed_b = GEN_SEEDS[kind]
    data: dict[str, Any] = {}
    for name, case in _LOSS_CASES[kind].items():
        rec = {"case": {k: (list(v) if isinstance(v, tuple) else v) for k, v in case.items()}, "gen_seed": seed_a,
               "run": _run_loss(flow_matching_loss, case, seed_a, global_seed=10)}
        if name == "main":
            rec["repeat_value"] = _run_loss(flow_matching_loss, case, seed_a, global_seed=11).get("value")
            rec["other_value"] = _run_loss(flow_matching_loss, case, seed_b, global_seed=10).get("value")
        data[name] = rec
    return data


def _rebuild(case: dict[str, Any], gen_seed: int) -> dict[str, np.ndarray]:
    """The judge's copy of a case, rebuilt from its seeds (``probe_seed``: under the salt in force): act, the
    contract's draws a0 and tau, the draws in the other order, and the check model's output on the
    contract's path (the reference the value is compared with)."""
    case = {**case, "shape": tuple(case["shape"])}
    obs, act = _loss_inputs(case)
    a0, tau = _draws(tuple(act.shape), gen_seed)
    a0_o, tau_o = _draws(tuple(act.shape), gen_seed, noise_first=False)
    return {"act": act.double().numpy(), "a0": a0.double().numpy(), "tau": tau.double().numpy(),
            "a0_other_order": a0_o.double().numpy(), "tau_other_order": tau_o.double().numpy(),
            "reference_out": np.asarray(_reference_outputs(case, a0, tau)).reshape(act.shape)}


_HOW = ("a0 = torch.randn(act.shape, generator=generator), then tau = torch.rand((B,), generator=generator); "
        "t = tau.view(B, *[1] * (act.dim() - 1)); a_tau = t * act + (1 - t) * a0; "
        "loss = ((v_model(obs, a_tau, tau) - (act - a0)) ** 2).reshape(B, -1).sum(-1).mean()")


def _loss_value(out: np.ndarray, target: np.ndarray) -> float:
    B = out.shape[0]
    return float(((out - target) ** 2).reshape(B, -1).sum(-1).mean())


def _explain_loss_error(run: dict[str, Any], what: str, B: int, shape: tuple[int, ...]) -> None:
    err, where = run["error"], run.get("where")
    at = f" at {where}" if where else ""
    hint = _HOW
    if "size of tensor" in err or "must match" in err or "broadcast" in err:
        if len(shape) > 1:
            hint = (f"act is a chunk here, of shape (B, Tp, D) = ({B}, {', '.join(map(str, shape))}): tau of shape "
                    "(B,) (or tau[:, None], which only fits (B, D)) does not broadcast over the chunk; reshape it to "
                    "(B, 1, 1), for any act: tau.view(B, *[1] * (act.dim() - 1))")
        else:
            hint = (f"tau has shape (B,) = ({B},) and act ({B}, {shape[0]}): broadcast tau over the action "
                    "dimensions with a trailing dimension, tau.view(B, *[1] * (act.dim() - 1)) (tau[:, None] for "
                    "(B, D)); pass tau itself, of shape (B,), to v_model")
    fail(f"{what} raised {err.split(':')[0]}{at}", expected="a scalar tensor (the flow-matching loss)", got=err,
         hint=hint)


def _diagnose_path(x: np.ndarray, act: np.ndarray, a0: np.ndarray, tau: np.ndarray, given: np.ndarray | None,
                   what: str, generic: bool = True) -> None:
    """Name how a_tau (x) differs from tau a + (1 - tau) a0 on the reproduced draws (a0, tau); with ``generic``,
    fail also where no named mistake matches."""
    B = act.shape[0]
    col = tau.reshape((B,) + (1,) * (act.ndim - 1))
    right = col * act + (1 - col) * a0
    ok = dict(rtol=1e-4, atol=1e-5)
    if np.allclose(x, right, **ok):
        return
    if np.allclose(x, (1 - col) * act + col * a0, **ok):
        fail(f"{what}: the path runs backwards in time: a_tau = (1 - tau) a + tau a0", expected="a_tau = tau a + "
             "(1 - tau) a0 (noise at tau = 0, data at tau = 1)", got="the data at tau = 0, the noise at tau = 1",
             hint="reversed time: in this course tau = 0 is the noise a0 and tau = 1 the action; flow_sample "
                  "integrates from 0 to 1")
    if np.allclose(x, np.sqrt(col) * act + np.sqrt(1 - col) * a0, **ok):
        fail(f"{what}: a_tau mixes with square roots, sqrt(tau) a + sqrt(1 - tau) a0", expected="a_tau = tau a + "
             "(1 - tau) a0, the straight line from a0 to a", got="the variance-preserving (diffusion) path",
             hint="the wrong mixing: flow matching's linear path has weights tau and 1 - tau, no square roots")
    for label, alt in (("tau a + a0", col * act + a0), ("a + (1 - tau) a0", act + (1 - col) * a0),
                       ("tau a0 + (1 - tau) a", col * a0 + (1 - col) * act), ("tau (a + a0)", col * (act + a0))):
        if np.allclose(x, alt, **ok):
            fail(f"{what}: a_tau is {label}, the wrong mixing of a and a0", expected="a_tau = tau a + (1 - tau) a0",
                 got=f"a_tau = {label}", hint="the point a fraction tau of the way from a0 to a: "
                                                 "tau * act + (1 - tau) * a0 (or torch.lerp(a0, act, tau))")
    if act.ndim == 2 and act.shape[1] == B:
        row = tau[None, :]
        if np.allclose(x, row * act + (1 - row) * a0, **ok):
            fail(f"{what}: tau is broadcast along the action dimension instead of the batch", expected="row b "
                 "mixed with tau[b]", got="column d mixed with tau[d]",
                 hint="tau has shape (B,); against (B, D) it needs a trailing dimension: tau[:, None], or for any "
                      "act tau.view(B, *[1] * (act.dim() - 1)) (a (B,) tensor broadcasts along the LAST axis)")
    with np.errstate(divide="ignore", invalid="ignore"):
        implied = (x - a0) / (act - a0)  # the mixing weight of every element, if a0 is the contract's
    flat = implied.reshape(B, -1)
    sane = np.abs(act - a0).reshape(B, -1) > 1e-2
    if np.all(np.isfinite(flat[sane])) and np.all((flat[sane] > -1e-4) & (flat[sane] < 1 + 1e-4)) and flat.shape[1] > 1:
        spread = np.array([np.ptp(r[s]) if s.sum() > 1 else 0.0 for r, s in zip(flat, sane)])
        if np.median(spread) > 1e-2:
            fail(f"{what}: a_tau mixes each element with its own tau: tau is drawn per element",
                 expected="one tau per row (sample), the same for all its action dims and chunk steps",
                 got="a different mixing weight in every element", hint="tau = torch.rand((B,), "
                 "generator=generator), then broadcast it: tau.view(B, *[1] * (act.dim() - 1))")
    if given is not None and np.allclose(x, given.reshape(col.shape) * act + (1 - given.reshape(col.shape)) * a0, **ok):
        return  # the path of the tau the model got, with the contract's noise: the tau itself is judged after
    if not generic:
        return
    k = np.unravel_index(int(np.argmax(np.abs(x - right))), x.shape)
    fail(f"{what}: the a_tau given to v_model is not tau a + (1 - tau) a0 for the contract's draws",
         expected=f"{right[k]:.6g} at index {tuple(int(i) for i in k)}", got=f"{x[k]:.6g}", hint=_HOW)


def judge_flow_matching_loss(data: dict[str, Any], expected: dict[str, Any] | None, hidden: bool = False) -> None:
    """A scalar on the graph; v_model(obs, a_tau, tau) once with tau (B,) float32 and a_tau = tau a + (1 - tau) a0;
    the value mean_b sum (v - (a - a0))^2; a0 then tau drawn from the generator, in that order."""
    require_expected(expected, "judge_flow_matching_loss")
    for name, rec in data.items():
        c, run = rec["case"], rec["run"]
        B, shape = c["B"], tuple(c["shape"])
        full = (B, *shape)
        kind = "a chunk" if len(shape) > 1 else "an action"
        what = f"flow_matching_loss on a batch of B={B}, act of shape {full} ({kind} per row; {name} case)"
        if run["type"] == "error":
            _explain_loss_error(run, what, B, shape)
        if run["type"] != "torch.Tensor":
            fail(f"{what} must return a torch tensor (a scalar, so that loss.backward() works)",
                 expected="torch.Tensor of shape ()", got=run["type"], hint="no .item() or float() on the loss")
        if run["shape"] != []:
            fail(f"{what} must return a scalar (0-dim) tensor", expected="shape ()", got=f"shape {tuple(run['shape'])}",
                 hint="sum the squared error over every dimension but the batch, then .mean() over the batch")
        call = run["call"]
        if call is None:
            fail(f"{what} never called v_model", expected="one call v_model(obs, a_tau, tau)", got="no call", hint=_HOW)
        if not run["requires_grad"] or not any(run.get("grads") or []):
            fail(f"{what}: the loss is not connected to the model's parameters, so loss.backward() cannot train it",
                 expected="requires_grad=True, gradients in every layer", got=f"requires_grad={run['requires_grad']}",
                 hint="compute the loss from v_model(obs, a_tau, tau) with torch operations; no .detach() or .item()")
        if not run["inputs_unchanged"]:
            fail(f"{what} changed its inputs in place", expected="obs and act unchanged", got="modified",
                 hint="build new tensors instead of act.mul_(...) or act += ...")
        if tuple(call["x_shape"]) != full or tuple(call["obs_shape"])[:1] != (B,):
            fail(f"{what}: v_model must be called on the whole batch, with a_tau of act's shape",
                 expected=f"a_tau of shape {full}", got=f"a_tau of shape {tuple(call['x_shape'])}", hint=_HOW)
        t_rec = call["tau"]
        ref_case = _rebuild(c, rec["gen_seed"])
        act, a0, tau = ref_case["act"], ref_case["a0"], ref_case["tau"]
        x = np.asarray(call["x"], dtype=np.float64).reshape(full)
        out = np.asarray(call["out"], dtype=np.float64).reshape(full)
        if t_rec["type"] != "torch.Tensor" or tuple(t_rec["shape"]) != (B,):
            got = f"{t_rec['type']}" if t_rec["type"] != "torch.Tensor" else f"a tensor of shape {tuple(t_rec['shape'])}"
            hint = "pass the tau you drew, torch.rand((B,), generator=generator), as it is: shape (B,)"
            if t_rec["type"] == "torch.Tensor" and tuple(t_rec["shape"]) == full:
                hint = ("one tau per row, not per element: tau = torch.rand((B,), generator=generator), broadcast "
                        "over the action dims only for the path")
            elif t_rec["type"] == "torch.Tensor" and len(t_rec["shape"]) > 1 and t_rec["shape"][0] == B:
                hint = ("keep the broadcast copy for the path, and hand v_model tau itself, of shape (B,): "
                        "v_model(obs, a_tau, tau)")
            elif t_rec["type"] == "torch.Tensor" and int(np.prod(t_rec["shape"] or [1])) == 1:
                hint = "one tau for the whole batch: draw one per row, tau = torch.rand((B,), generator=generator)"
            fail(f"{what}: v_model was called with the wrong tau: it takes one time per row, shape (B,)",
                 expected=f"a float32 tensor of shape ({B},)", got=got, hint=hint)
        if t_rec["dtype"] != "float32":
            fail(f"{what}: v_model was called with the wrong tau: the time must be a float32 tensor in [0, 1]",
                 expected="dtype float32 (like act)", got=f"dtype {t_rec['dtype']}",
                 hint="tau = torch.rand((B,), generator=generator) is float32 in [0, 1); no rounding, no "
                      "integer timesteps (those are diffusion's)")
        given = np.asarray(t_rec["values"], dtype=np.float64)
        if given.min() < 0 or given.max() > 1:
            fail(f"{what}: v_model was called with the wrong tau: times outside [0, 1]", expected="tau in [0, 1)",
                 got=f"tau from {given.min():.4g} to {given.max():.4g}",
                 hint="flow matching's time runs from 0 to 1: tau = torch.rand((B,), generator=generator), unscaled")
        if B > 8 and np.ptp(given) == 0:
            fail(f"{what} uses one tau for the whole batch", expected=f"B={B} times, one per sample",
                 got=f"tau = {given[0]:.4g} for every sample",
                 hint="draw a time per sample: tau = torch.rand((B,), generator=generator)")
        if name == "main":
            _judge_main_properties(rec, run, act, x, out, given, what, a0, tau)
        # against the contract's draws, reproduced from a fresh generator with the same seed
        a0_o, tau_o = ref_case["a0_other_order"], ref_case["tau_other_order"]
        col_o = tau_o.reshape((B,) + (1,) * len(shape))
        if np.allclose(given, tau_o, rtol=1e-5, atol=1e-6) and np.allclose(x, col_o * act + (1 - col_o) * a0_o,
                                                                            rtol=1e-4, atol=1e-5):
            fail(f"{what}: the draws are in the other order (tau first, then a0)", expected="a0 first, then tau",
                 got="tau first", hint="draw in the order of the contract: " + _HOW)
        _diagnose_path(x, act, a0, tau, given, what)
        if not np.allclose(given, tau, rtol=1e-5, atol=1e-6):
            if np.allclose(given, 1 - tau, rtol=1e-5, atol=1e-6):
                fail(f"{what}: v_model was called with the wrong tau, 1 - tau", expected="the tau of the path, "
                     "tau = torch.rand((B,), generator=generator)", got="1 - tau",
                     hint="reversed time: tau = 0 is the noise, tau = 1 the action, in the path and in the call")
            if np.allclose(given, tau_o, rtol=1e-5, atol=1e-6):
                fail(f"{what}: the draws are in the other order (tau first, then a0)", expected="a0 first, then tau",
                     got="tau first", hint="draw in the order of the contract: " + _HOW)
            fail(f"{what}: the tau given to v_model is not the contract's draw from the generator",
                 expected=list(tau[:4]), got=list(given[:4]), hint="draw in this order: " + _HOW)
        want = _loss_value(ref_case["reference_out"], act - a0)
        value = run["value"]
        if not close(value, want, rtol=1e-4, atol=1e-6):
            _diagnose_value(value, want, out, act, a0, x, B, full, what)
        ref = expected[name]["run"]["value"]
        if not close(value, ref, rtol=1e-4, atol=1e-6):
            fail(f"{what}: the loss differs from the reference's for the same generator", expected=ref, got=value,
                 hint="draw in this order: " + _HOW)


def _diagnose_value(value: float | None, want: float, out: np.ndarray, act: np.ndarray, a0: np.ndarray,
                    x: np.ndarray, B: int, full: tuple[int, ...], what: str) -> None:
    n = int(np.prod(full[1:]))
    hint = "the squared error of v_model's output against the target a - a0, summed over every dimension but the " \
           "batch, then averaged over the batch"
    if close(value, want / n, rtol=1e-4):
        hint = (f"your value is 1/{n} of the expected one: you took the mean over all elements; sum over the action "
                "dims (and chunk steps), average over the batch: .reshape(B, -1).sum(-1).mean()")
    elif close(value, want * B, rtol=1e-4):
        hint = "your value is B times the expected one: you summed over the batch; average over it"
    elif close(value, want / 2, rtol=1e-4):
        hint = "your value is half the expected one: no factor 1/2"
    elif close(value, _loss_value(out, a0 - act), rtol=1e-4):
        hint = ("the target is a0 - a, the velocity of the path backwards: a_tau moves from a0 (tau = 0) to a "
                "(tau = 1), so d a_tau / d tau = a - a0")
    elif close(value, _loss_value(out, act), rtol=1e-4):
        hint = "the target is the action a; the model predicts the velocity a - a0"
    elif close(value, _loss_value(out, a0), rtol=1e-4) or close(value, _loss_value(out, -a0), rtol=1e-4):
        hint = "the target is the noise (that is diffusion's epsilon); the model predicts the velocity a - a0"
    elif close(value, _loss_value(out, x), rtol=1e-4):
        hint = "the target is a_tau itself; it is the velocity a - a0"
    fail(f"{what}: the loss is not the squared error against the velocity a - a0",
         expected=f"mean_b sum (v_model(obs, a_tau, tau) - (a - a0))^2 = {want:.6g}", got=value, hint=hint)


def _judge_main_properties(rec: dict[str, Any], run: dict[str, Any], act: np.ndarray, x: np.ndarray,
                           out: np.ndarray, given: np.ndarray, what: str, a0_ref: np.ndarray,
                           tau_ref: np.ndarray) -> None:
    """What holds whatever the draw order: the noise in a_tau is standard normal for the tau the model got, the
    value is the squared error against a - a0 for that noise, and the generator (only it) is used."""
    B = act.shape[0]
    col = given.reshape((B,) + (1,) * (act.ndim - 1))
    with np.errstate(divide="ignore", invalid="ignore"):
        a0 = (x - col * act) / (1 - col)  # the noise a_tau carries, if it is on the straight line
    keep = np.broadcast_to(col < 0.98, a0.shape)
    vals = a0[keep]
    n = vals.size
    m, v = (float(vals.mean()), float(vals.var())) if n else (float("nan"), float("nan"))
    normal = n > 10 and abs(m) < 5 / math.sqrt(n) and 1 - 6 * math.sqrt(2 / n) < v < 1 + 6 * math.sqrt(2 / n)
    if not normal:
        _diagnose_path(x, act, a0_ref, tau_ref, None, what, generic=False)  # a wrong path named on the draws
        if np.allclose(given, 1 - tau_ref, rtol=1e-5, atol=1e-6):
            fail(f"{what}: v_model was called with the wrong tau, 1 - tau", expected="the tau of the path",
                 got="1 - tau", hint="reversed time: tau = 0 is the noise, tau = 1 the action, in the path and in "
                                     "the call: v_model(obs, a_tau, tau)")
        hint = "a0 = torch.randn(act.shape, generator=generator) (standard normal); a_tau = tau a + (1 - tau) a0"
        if abs(m - 0.5) < 0.05 and abs(v - 1 / 12) < 0.02:
            hint = "the noise looks uniform on [0, 1] (torch.rand): use torch.randn for a0"
        fail(f"{what}: the a_tau given to v_model is not tau a + (1 - tau) a0 with standard normal a0 for the tau "
             "it was given", expected="a0 = (a_tau - tau a) / (1 - tau) with mean 0, variance 1",
             got=f"mean {m:.3f}, variance {v:.3f}", hint=hint)
    value = run["value"]
    want = _loss_value(out, act - a0)
    if not close(value, want, rtol=1e-4, atol=1e-6):
        _diagnose_value(value, want, out, act, a0, x, B, act.shape, what)
    if not close(rec["repeat_value"], value, rtol=1e-6, atol=1e-9):
        fail(f"{what} draws from torch's global random generator: the same generator seed gave another loss",
             expected=value, got=rec["repeat_value"],
             hint="draw a0 and tau with generator=generator: torch.randn(act.shape, generator=generator), "
                  "torch.rand((B,), generator=generator)")
    if close(rec["other_value"], value, rtol=1e-9, atol=0.0):
        fail(f"{what}: generators with different seeds gave exactly the same loss: the generator is not used",
             expected="another loss for another seed", got=rec["other_value"],
             hint="pass generator=generator to torch.randn and torch.rand")


# ====================================================================== flow_sample: the exact velocity field


def mixture_velocity(x: np.ndarray, tau: float, means: np.ndarray, weights: np.ndarray, std: float) -> np.ndarray:
    """The exact marginal velocity E[a - a0 | a_tau = x] of the linear path from N(0, I) to the mixture
    ``sum_k w_k N(means[b, k], std^2 I)`` (per row b; the module docstring derives it), in float64.

    x (B, D), means (B, K, D), weights (K,) -> (B, D).
    """
    var = tau ** 2 * std ** 2 + (1.0 - tau) ** 2                    # Var[a_tau | k], per dimension
    gain = (tau * std ** 2 - (1.0 - tau)) / var                       # Cov[a - a0, a_tau | k] / Var[a_tau | k]
    diff = x[:, None, :] - tau * means                                # (B, K, D): x - E[a_tau | k]
    logp = np.log(weights)[None, :] - 0.5 * (diff ** 2).sum(-1) / var  # (B, K): equal variances cancel
    logp -= logp.max(1, keepdims=True)
    r = np.exp(logp)
    r /= r.sum(1, keepdims=True)                                      # responsibilities r_k(x)
    return (r[..., None] * (means + gain * diff)).sum(1)              # sum_k r_k E[a - a0 | x, k]


class MixtureVelocity:
    """``v_model(obs, a_tau, tau)`` for data ``a | obs ~ sum_k w_k N(mu_k + obs[:, :D], s^2 I)``: the exact
    velocity field (``mixture_velocity``), evaluated at each row's tau; records the times it is called with."""

    def __init__(self, weights: list[float], means: list[list[float]], std: float):
        self.w = np.asarray(weights, dtype=np.float64)
        self.mu = np.asarray(means, dtype=np.float64)  # (K, D)
        self.std = float(std)
        self.calls: list[dict[str, Any]] = []
        self.first_x: Any = None

    def __call__(self, obs: torch.Tensor, a_tau: torch.Tensor, tau: Any) -> torch.Tensor:
        B, D = a_tau.shape
        rec = _tau_record(tau, B)
        t = _tau_per_row(tau, B).numpy()
        self.calls.append({"tau": float(t[0]), "same": bool(np.all(t == t[0])), "type": rec["type"],
                           "shape": rec.get("shape"), "dtype": rec.get("dtype")})
        if self.first_x is None:
            self.first_x = a_tau.detach().double().clone()
        x = a_tau.detach().double().numpy()
        means = self.mu[None] + obs[:, None, :D].detach().double().numpy()  # (B, K, D)
        out = np.empty_like(x)
        for value in np.unique(t):  # rows at the same time together (a correct sampler: all of them)
            rows = t == value
            out[rows] = mixture_velocity(x[rows], float(value), means[rows], self.w, self.std)
        return torch.from_numpy(out).to(a_tau.dtype)


_MIXTURES: dict[str, dict[str, Any]] = {
    "visible": {"weights": [0.5, 0.3, 0.2], "means": [[-0.6, 0.4], [0.6, 0.4], [0.0, -0.6]], "std": 0.1,
                "B": 2000, "O": 3, "many_steps": 200, "few_steps": 4, "B_few": 64, "seed": 51, "gen_seeds": (1, 2)},
    "hidden": {"weights": [0.3, 0.7], "means": [[0.5, -0.5], [-0.5, 0.5]], "std": 0.12,
               "B": 1600, "O": 2, "many_steps": 160, "few_steps": 5, "B_few": 48, "seed": 52, "gen_seeds": (3, 4)},
}
WEIGHT_TOL = 0.045   # |weight - true weight| (binomial sd at B=1600 and w=0.5: 0.0125)
MEAN_TOL = 0.04      # |component mean - true mean| per coordinate
STD_RATIO = (0.85, 1.15)  # component spread / the true std
FAR = 0.4            # a sample farther than this from every mean lands between the modes
FAR_MAX = 0.03


def _sampler_obs(mix: dict[str, Any], B: int, salt: int = 0) -> torch.Tensor:
    rng = np.random.default_rng(probe_seed(mix["seed"] + salt))
    return f32(rng.uniform(-0.3, 0.3, size=(B, mix["O"])))


def _run_sampler(flow_sample: Callable[..., Any], mix: dict[str, Any], B: int, n_steps: int, gen_seed: int,
                 global_seed: int, salt: int = 0) -> dict[str, Any]:
    D = len(mix["means"][0])
    model = MixtureVelocity(mix["weights"], mix["means"], mix["std"])
    obs = _sampler_obs(mix, B, salt)
    kept = unchanged(obs)
    gen = torch.Generator().manual_seed(probe_seed(gen_seed))
    rec: dict[str, Any] = {"B": B, "n_steps": n_steps}
    with isolated_rng(global_seed):
        try:
            out = flow_sample(model, obs, D, n_steps, gen)
        except (RuntimeError, IndexError, ValueError, TypeError, ZeroDivisionError) as exc:
            rec.update(type="error", error=f"{type(exc).__name__}: {first_line(exc)}", where=student_line(exc),
                       calls=model.calls)
            return rec
    rec["type"] = type_name(out)
    if isinstance(out, torch.Tensor):
        rec.update(shape=list(out.shape), floating=bool(out.is_floating_point()),
                   finite=bool(torch.all(torch.isfinite(out.detach().double()))))
    fresh = torch.Generator().manual_seed(probe_seed(gen_seed))
    start = torch.randn((B, D), generator=fresh)  # the contract's starting noise, again
    rec["one_draw_only"] = bool(torch.equal(gen.get_state(), fresh.get_state()))
    rec["generator_used"] = not bool(torch.equal(gen.get_state(),
                                                 torch.Generator().manual_seed(probe_seed(gen_seed)).get_state()))
    rec["start"] = plain(start.double().reshape(-1))
    rec["first_x"] = plain(model.first_x.reshape(-1)) if model.first_x is not None else None
    rec["shift"] = plain(obs[:, :D].double().reshape(-1))
    rec["calls"] = model.calls
    rec["inputs_unchanged"] = kept()
    if isinstance(out, torch.Tensor) and tuple(out.shape) == (B, D) and rec["finite"]:
        rec["values"] = plain(out.detach().double().reshape(-1))
    return rec


def _sample_stats(rec: dict[str, Any], mix: dict[str, Any]) -> dict[str, Any]:
    """Replace the many samples by what the judge compares: weights, means, spread, share between the modes."""
    values = rec.pop("values", None)
    for key in ("start", "first_x", "shift"):
        if rec.get(key) is not None:
            rec[key] = rec[key][:16]
    if values is None:
        return rec
    B, D = rec["B"], len(mix["means"][0])
    x = np.asarray(values).reshape(B, D) - np.asarray(_sampler_obs(mix, B)[:, :D], dtype=np.float64)
    mu = np.asarray(mix["means"], dtype=np.float64)
    dist = np.linalg.norm(x[:, None, :] - mu[None], axis=-1)  # (B, K)
    k = dist.argmin(1)
    K = len(mix["weights"])
    rec["head"] = values[: 4 * D]
    rec["weights"] = [float((k == j).mean()) for j in range(K)]
    rec["means"] = [x[k == j].mean(0).tolist() if (k == j).any() else None for j in range(K)]
    rec["stds"] = [float(x[k == j].std(0, ddof=1).mean()) if (k == j).sum() > 2 else None for j in range(K)]
    rec["far"] = float((dist.min(1) > FAR).mean())
    rec["calls"] = rec["calls"][:4] + rec["calls"][-4:] if len(rec["calls"]) > 8 else rec["calls"]
    rec["n_calls"] = len(rec["calls"]) if "n_calls" not in rec else rec["n_calls"]
    return rec


def probe_flow_sample(flow_sample: Callable[..., Any], hidden: bool = False) -> dict[str, Any]:
    """Samples with the exact velocity field of a known mixture: many Euler steps (the mixture must come
    back), a few steps and one step (against the judge's own Euler integration of the same field), the few
    steps again with the same generator seed under another global seed, and with another seed."""
    mix = _MIXTURES["hidden" if hidden else "visible"]
    seed_a, seed_b = mix["gen_seeds"]
    many = _run_sampler(flow_sample, mix, mix["B"], mix["many_steps"], seed_a, 10)
    many["n_calls"] = len(many.get("calls") or [])
    many = _sample_stats(many, mix)
    few = _run_sampler(flow_sample, mix, mix["B_few"], mix["few_steps"], seed_a, 10, salt=1)
    one = _run_sampler(flow_sample, mix, 8, 1, seed_a, 10, salt=2)
    repeat = _run_sampler(flow_sample, mix, mix["B_few"], mix["few_steps"], seed_a, 11, salt=1)
    other = _run_sampler(flow_sample, mix, mix["B_few"], mix["few_steps"], seed_b, 10, salt=1)
    return {"mixture": {k: (list(v) if isinstance(v, tuple) else v) for k, v in mix.items()},
            "many": many, "few": few, "one_step": one,
            "repeat_values": repeat.get("values"), "other_values": other.get("values")}


_DRAW = "a = torch.randn((B, act_dim), generator=generator), and no other random draw"
_RECIPE = ("a = torch.randn((B, act_dim), generator=generator); dt = 1 / n_steps; for k in range(n_steps): "
           "tau = torch.full((B,), k / n_steps); a = a + dt * v_model(obs, a, tau); return a")


def euler_reference(start: np.ndarray, shift: np.ndarray, mix: dict[str, Any], n_steps: int,
                    dt: bool = True) -> np.ndarray:
    """The judge's own Euler integration of the exact field from ``start`` (B, D), tau = 0 -> 1, in float64
    (``dt=False``: steps of size 1 instead of 1 / n_steps, the missing dt, for the diagnosis)."""
    means = np.asarray(mix["means"], dtype=np.float64)[None] + shift[:, None, :]
    w = np.asarray(mix["weights"], dtype=np.float64)
    x = start.copy()
    for k in range(n_steps):
        v = mixture_velocity(x, k / n_steps, means, w, mix["std"])
        x = x + v / n_steps if dt else x + v
    return x


def _judge_run_basics(rec: dict[str, Any], what: str, D: int) -> None:
    B, n = rec["B"], rec["n_steps"]
    if rec["type"] == "error":
        fail(f"{what} raised {rec['error'].split(':')[0]}" + (f" at {rec['where']}" if rec.get("where") else ""),
             expected=f"a tensor of shape ({B}, {D})", got=rec["error"], hint=_RECIPE)
    if rec["type"] != "torch.Tensor":
        fail(f"{what} must return a torch tensor", expected=f"torch.Tensor of shape ({B}, {D})", got=rec["type"],
             hint="stay in torch: no .numpy() or .tolist()")
    if tuple(rec["shape"]) != (B, D):
        fail(f"{what} returned a tensor of the wrong shape", expected=f"shape ({B}, {D})",
             got=f"shape {tuple(rec['shape'])}", hint=_RECIPE)
    if not rec["floating"] or not rec["finite"]:
        fail(f"{what} returned non-finite or integer values", expected="finite float32 samples",
             got="NaN/inf" if rec["floating"] else "an integer tensor", hint=_RECIPE)
    if not rec["inputs_unchanged"]:
        fail(f"{what} changed obs in place", expected="obs unchanged", got="modified", hint="build new tensors")
    calls = rec["calls"]
    if not calls:
        fail(f"{what} never called v_model", expected=f"{n} calls, one per Euler step", got="no call",
             hint="off by one? for k in range(n_steps) makes n_steps calls, the first at k = 0; " + _RECIPE)
    bad = next((c for c in calls if c["type"] != "torch.Tensor" or tuple(c["shape"] or ()) != (B,)
                or c["dtype"] != "float32"), None)
    if bad is not None:
        got = bad["type"] if bad["type"] != "torch.Tensor" else f"a {bad['dtype']} tensor of shape {tuple(bad['shape'])}"
        fail(f"{what}: v_model was called with the wrong tau: one time per row, a float32 tensor of shape (B,)",
             expected=f"torch.full(({B},), k / n_steps), float32", got=got,
             hint="tau = torch.full((B,), k / n_steps): the model takes one time per row, as in flow_matching_loss")
    if not all(c["same"] for c in calls):
        fail(f"{what}: within a step all rows must be at the same time", expected="tau = torch.full((B,), k / n_steps)",
             got="different times in one call", hint=_RECIPE)


def _judge_schedule(taus: list[float], n: int, what: str) -> None:
    want = [k / n for k in range(n)]
    if len(taus) == len(want) and np.allclose(taus, want, atol=1e-6):
        return
    if len(taus) > 1 and taus[0] > taus[-1]:
        fail(f"{what}: the steps run backwards in time, from tau = {taus[0]:.3g} down to {taus[-1]:.3g}",
             expected=f"tau = {', '.join(f'{t:.3g}' for t in want[:4])}, ... (0 to 1)",
             got=f"tau = {', '.join(f'{t:.3g}' for t in taus[:4])}, ...",
             hint="reversed time: the noise is at tau = 0 and the action at tau = 1, so integrate forwards, "
                  "tau = k / n_steps for k = 0, ..., n_steps - 1")
    if len(taus) == n + 1:
        fail(f"{what}: {n + 1} Euler steps for n_steps = {n}, one too many", expected=f"{n} calls of v_model",
             got=f"{len(taus)} calls, tau = {', '.join(f'{t:.3g}' for t in taus[-3:])} at the end",
             hint="off by one: for k in range(n_steps), tau = k / n_steps (the last step starts at 1 - 1/n_steps)")
    if len(taus) == n - 1:
        fail(f"{what}: {n - 1} Euler steps for n_steps = {n}, one too few", expected=f"{n} calls of v_model",
             got=f"{len(taus)} calls", hint="off by one: for k in range(n_steps), from tau = 0")
    if len(taus) == 2 * n:
        fail(f"{what}: two v_model calls per step: that is not Euler's method (Heun's or the midpoint's?)",
             expected=f"{n} calls, one per step", got=f"{len(taus)} calls", hint=_RECIPE)
    if len(taus) == n and n > 1 and np.allclose(taus, [k / (n - 1) for k in range(n)], atol=1e-6):
        fail(f"{what}: the times are linspace(0, 1, n_steps): off by one, the last step starts at tau = 1",
             expected=f"tau = k / n_steps: {', '.join(f'{t:.3g}' for t in want)}",
             got=f"tau = {', '.join(f'{t:.3g}' for t in taus)}",
             hint="off by one: n_steps steps of 1 / n_steps start at 0, 1/n, ..., 1 - 1/n "
                  "(torch.linspace(0, 1, n_steps + 1)[:-1])")
    if len(taus) == n and np.allclose(taus, [(k + 1) / n for k in range(n)], atol=1e-6):
        fail(f"{what}: v_model was called with the wrong tau, the time at the end of each step",
             expected=f"tau = k / n_steps: {', '.join(f'{t:.3g}' for t in want)}",
             got=f"tau = {', '.join(f'{t:.3g}' for t in taus)}",
             hint="Euler evaluates the velocity at the start of the step: tau = k / n_steps for k = 0, ..., n_steps - 1")
    if len(taus) == n and np.allclose(taus, list(range(n)), atol=1e-6) and n > 1:
        fail(f"{what}: v_model was called with the wrong tau, the step index k", expected="tau = k / n_steps in [0, 1)",
             got=f"tau = {', '.join(f'{t:.3g}' for t in taus)}", hint="divide by n_steps: tau = k / n_steps")
    fail(f"{what}: v_model was called at the wrong times", expected=f"tau = {', '.join(f'{t:.3g}' for t in want[:6])}",
         got=f"tau = {', '.join(f'{t:.3g}' for t in taus[:6])}" + (" ..." if len(taus) > 6 else "")
         + f" ({len(taus)} calls)", hint=_RECIPE)


def _judge_start(rec: dict[str, Any], what: str) -> None:
    start, first = rec["start"], rec["first_x"]
    if first is None or allclose(first[: len(start)], start[: len(first)], rtol=1e-5, atol=1e-6):
        return
    f = np.asarray(first)
    if np.allclose(f, 0):
        hint = "the start is zeros: flow matching starts from noise, " + _DRAW
    elif f.min() >= 0 and f.max() <= 1:
        hint = "the start looks uniform on [0, 1] (torch.rand): use torch.randn, " + _DRAW
    elif not rec["generator_used"]:
        fail(f"{what} draws its starting noise from torch's global random generator: the generator is not used",
             expected=list(start[:4]), got=list(first[:4]), hint="draw the start with the generator: " + _DRAW)
    else:
        hint = "start from " + _DRAW
    fail(f"{what}: the first a given to v_model is not the starting noise the generator gives",
         expected=list(start[:4]), got=list(first[:4]), hint=hint)


def judge_flow_sample(data: dict[str, Any], expected: dict[str, Any] | None, hidden: bool = False) -> None:
    """Euler steps at tau = k / n_steps from the generator's noise; the mixture recovered with many steps, the
    judge's own Euler integration of the exact field matched with few; the generator used, once."""
    require_expected(expected, "judge_flow_sample")
    mix = data["mixture"]
    D = len(mix["means"][0])
    for key in ("few", "one_step"):  # a few steps first: their times tell the schedule apart best
        rec = data[key]
        n = rec["n_steps"]
        what = f"flow_sample with n_steps={n} and the exact velocity field of a {len(mix['weights'])}-component mixture"
        _judge_run_basics(rec, what, D)
        _judge_schedule([c["tau"] for c in rec["calls"]], n, what)
    for key in ("one_step", "few"):
        rec = data[key]
        n, B = rec["n_steps"], rec["B"]
        what = f"flow_sample with n_steps={n} and the exact velocity field of a {len(mix['weights'])}-component mixture"
        _judge_start(rec, what)
        if rec["generator_used"] and not rec["one_draw_only"]:
            fail(f"{what}: the generator was used for more than the starting noise: fresh noise at each step",
                 expected="one draw, " + _DRAW, got="more random draws",
                 hint="the flow is an ODE: given the start, Euler's steps are deterministic (no noise in the steps)")
        start = np.asarray(rec["start"]).reshape(B, D)
        shift = np.asarray(rec["shift"]).reshape(B, D)
        want = euler_reference(start, shift, mix, n)
        got = np.asarray(rec["values"]).reshape(B, D)
        if np.allclose(got, want, rtol=1e-4, atol=1e-5):
            continue
        hint = _RECIPE
        if np.allclose(got, start, atol=1e-6):
            hint = "the samples are the starting noise: update a with each step, a = a + dt * v"
        elif np.allclose(got, euler_reference(start, shift, mix, n, dt=False), rtol=1e-4, atol=1e-5):
            hint = "each step must be scaled by dt = 1 / n_steps: a = a + dt * v_model(obs, a, tau)"
        elif got.max() <= 1 + 1e-6 and got.min() >= -1 - 1e-6 and not (want.max() <= 1 and want.min() >= -1):
            hint = "the samples are clipped to [-1, 1]: return a as the steps leave it"
        fail(f"{what}: from the same starting noise the samples differ from an Euler integration of the exact field",
             expected=[round(v, 5) for v in want.reshape(-1)[:4]], got=[round(v, 5) for v in got.reshape(-1)[:4]],
             hint=hint)
    for key in ("one_step", "few"):
        ref = expected[key]
        if not allclose(data[key]["values"], ref["values"], rtol=1e-4, atol=1e-5):
            fail(f"flow_sample with n_steps={data[key]['n_steps']}: the samples differ from the reference's for the "
                 "same generator", expected=ref["values"][:4], got=data[key]["values"][:4], hint=_RECIPE)
    few = data["few"]["values"]
    what = f"flow_sample with n_steps={data['few']['n_steps']}"
    if data["repeat_values"] != few:
        fail(f"{what} draws from torch's global random generator: the same generator seed gave other samples",
             expected=few[:4], got=(data["repeat_values"] or [])[:4], hint="draw the start with the generator: " + _DRAW)
    if data["other_values"] == few:
        fail(f"{what}: generators with different seeds gave exactly the same samples: the generator is not used",
             expected="other samples for another seed", got="identical samples", hint="pass it on: " + _DRAW)
    _judge_many(data["many"], mix, D)


def _judge_many(rec: dict[str, Any], mix: dict[str, Any], D: int) -> None:
    n = rec["n_steps"]
    what = f"flow_sample with n_steps={n} and the exact velocity field of a {len(mix['weights'])}-component mixture"
    _judge_run_basics(rec, what, D)
    if rec["n_calls"] != n:
        fail(f"{what}: {rec['n_calls']} calls of v_model", expected=f"{n} calls", got=f"{rec['n_calls']}",
             hint="off by one? for k in range(n_steps): one call per step")
    hint = "with many small steps Euler follows the flow from N(0, I) onto the data; " + _RECIPE
    if rec["far"] > FAR_MAX:
        fail(f"{what}: {rec['far']:.0%} of the samples land between the modes of the mixture",
             expected=f"samples near the modes {mix['means']} (at most {FAR_MAX:.0%} farther than {FAR})",
             got=f"{rec['far']:.0%}", hint=hint)
    judge_recovery(rec, mix["weights"], mix["means"], what, hint, WEIGHT_TOL, MEAN_TOL)
    for j in range(len(mix["weights"])):
        s = rec["stds"][j]
        if s is None or not (STD_RATIO[0] * mix["std"] <= s <= STD_RATIO[1] * mix["std"]):
            fail(f"{what}: the samples have the wrong spread around the mixture's means (component {j})",
                 expected=f"std {mix['std']} (x {STD_RATIO[0]}-{STD_RATIO[1]})",
                 got=f"std {s if s is None else round(s, 4)}", hint=hint)


# ====================================================================== registry

CHECKS: dict[str, Check] = {
    "flow_matching_loss": Check("flow_matching_loss", ("flow_matching_loss",), probe_flow_matching_loss,
                                judge_flow_matching_loss, points=3),
    "flow_sample": Check("flow_sample", ("flow_sample",), probe_flow_sample, judge_flow_sample, points=3),
}


# ====================================================================== the notebook's front ends

check_flow_matching_loss = front_end(CHECKS, "flow_matching_loss", NOTEBOOK,
    "Check ``flow_matching_loss(v_model, obs, act, generator=None) -> ()``.")
check_flow_sample = front_end(CHECKS, "flow_sample", NOTEBOOK,
    "Check ``flow_sample(v_model, obs, act_dim, n_steps, generator=None) -> (B, act_dim)`` with the exact field.")
