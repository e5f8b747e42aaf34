"""Checks of notebook 04 (diffusion policies): the schedule, the forward process, the loss,
the DDPM step, the DDPM and DDIM samplers, and their integration in the kit's policy.

Each ``check_<name>(...)`` runs a probe (calls the student's functions on inputs
chosen here and returns plain data) and a judge (raises ``AssertionError`` with
what was expected, what came back and a hint); see ``autograder.core``.

Values are compared with the reference data in
``autograder/expected/04_diffusion.json`` (the same probes run on
``solutions/`` by ``course-il assign``) and with properties that need no
reference: the last beta is clipped, ``q_sample`` with zero noise scales
``x0`` by ``sqrt(alpha_bar_t)``, the loss is the epsilon-MSE of the noise that
the noised action actually carries, the step adds no noise at ``t = 0``.

**The samplers are checked without any training.** The probes drive them with
the exact noise predictor of a known Gaussian mixture: when the data are
``x0 ~ sum_k w_k N(mu_k, sigma^2 I)``, the noised data
``x_t = sqrt(ab_t) x0 + sqrt(1 - ab_t) eps`` are again a Gaussian mixture, with
means ``sqrt(ab_t) mu_k`` and variances ``ab_t sigma^2 + 1 - ab_t``, so the
score ``grad log p_t(x)`` and hence ``eps*(x, t) = -sqrt(1 - ab_t) grad log p_t(x)``
are closed form. A correct sampler then recovers the mixture — its weights,
means and spread — up to sampling error and the discretisation of the reverse
process, which the tolerances below allow for (measured with the reference).
The mixture is shifted by the observation, so the sampler must hand ``obs``
to the model row by row. The predictor also records the timesteps it is called
with, which shows the order of the loop directly.

Schedules used by the probes are deliberately *not* the cosine schedule (a
log-SNR-linear one and random ones), so the samplers and the step are graded
independently of ``cosine_beta_schedule``.
"""

from __future__ import annotations

import functools
import inspect
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from torch import nn

from autograder.core import (Check, allclose, call_student, close, f32, fail, front_end, install_stand_ins,
                             integration_probe, isolated_rng, judge_recovery, judge_success, plain, probe_loss,
                             probe_seed, recipe_budget, require_expected, seeded_parameters, type_name, unchanged,
                             warm_checks)
from course_il.recipe import Recipe

NOTEBOOK = "04_diffusion"

# ====================================================================== shared



def _tensor_record(out: Any, limit: int = 4096) -> dict[str, Any]:
    """What came back, as plain data: type, shape, dtype, values (first ``limit``), finiteness."""
    rec: dict[str, Any] = {"type": type_name(out)}
    if isinstance(out, torch.Tensor):
        flat = out.detach().reshape(-1)
        rec.update(shape=list(out.shape), dtype=str(out.dtype).replace("torch.", ""),
                   floating=bool(out.is_floating_point()))
        if out.is_floating_point():
            flat = flat.double()
            rec["finite"] = bool(torch.all(torch.isfinite(flat)))
            rec["values"] = plain(torch.nan_to_num(flat[:limit], nan=1e30, posinf=1e30, neginf=-1e30))
        else:
            rec["finite"] = True
            rec["values"] = plain(flat[:limit].double())
    return rec


def _require_tensor(rec: dict[str, Any], what: str, shape: tuple[int, ...], hint: str) -> None:
    if rec.get("error"):
        fail(f"{what} raised an error", expected=f"a tensor of shape {shape}", got=rec["error"], hint=hint)
    if rec["type"] != "torch.Tensor":
        fail(f"{what} must return a torch tensor", expected=f"torch.Tensor of shape {shape}", got=rec["type"],
             hint="stay in torch: no .numpy(), .tolist() or Python floats")
    if tuple(rec["shape"]) != tuple(shape):
        fail(f"{what} returned a tensor of the wrong shape", expected=f"shape {shape}",
             got=f"shape {tuple(rec['shape'])}", hint=hint)
    if not rec.get("floating", True):
        fail(f"{what} must return a floating-point tensor", expected="float32 (or float64)",
             got=rec["dtype"], hint="compute in floating point: torch.float32")
    if not rec.get("finite", True):
        fail(f"{what} returned NaN or infinite values", expected="finite values", got="NaN/inf",
             hint="a division by sqrt(1 - alpha_bar) or by sqrt(alpha_bar) where it is 0, or a log of 0?")


_call = functools.partial(call_student, errors=(RuntimeError, IndexError, ValueError))
"""call the student's function: shape errors become data (the judge explains them), other errors propagate"""


# ====================================================================== cosine_beta_schedule

# case name -> (T, s or None for the default). The s = 0 case is for diagnosis only
# (a schedule without the offset); its own values are not judged.
_SCHEDULE_CASES: dict[str, dict[str, tuple[int, float | None]]] = {
    "visible": {"main": (50, None), "short": (10, None), "other_s": (20, 0.02), "same_T_default": (20, None),
                "no_offset": (50, 0.0)},
    "hidden": {"main": (100, None), "short": (7, None), "one_step": (1, None), "other_s": (30, 0.05),
               "same_T_default": (30, None), "no_offset": (100, 0.0)},
}
MAX_BETA = 0.999


def probe_cosine_beta_schedule(cosine_beta_schedule: Callable[..., Any], hidden: bool = False) -> dict[str, Any]:
    """Calls ``cosine_beta_schedule(T)`` / ``(T, s=...)`` for the cases of ``_SCHEDULE_CASES``."""
    data: dict[str, Any] = {}
    with isolated_rng(0):
        for name, (T, s) in _SCHEDULE_CASES["hidden" if hidden else "visible"].items():
            out, err = _call(cosine_beta_schedule, T) if s is None else _call(cosine_beta_schedule, T, s=s)
            rec = _tensor_record(out) if err is None else {"type": "error", "error": err}
            rec.update(T=T, s=s)
            data[name] = rec
    return data


def _implied_alphas_cumprod(betas: list[float]) -> np.ndarray:
    return np.cumprod(1.0 - np.asarray(betas, dtype=np.float64))


def judge_cosine_beta_schedule(data: dict[str, Any], expected: dict[str, Any] | None, hidden: bool = False) -> None:
    """The betas of the cosine schedule, clipped at 0.999 (Nichol & Dhariwal 2021, eq. 17)."""
    require_expected(expected, "judge_cosine_beta_schedule")
    formula = ("alpha_bar(t) = f(t) / f(0) with f(t) = cos^2(((t / T + s) / (1 + s)) * pi / 2) on the grid "
               "t = 0, 1, ..., T, and betas[t] = 1 - alpha_bar(t + 1) / alpha_bar(t), clipped to at most 0.999")
    for name, rec in data.items():
        if name == "no_offset":
            continue
        T, s = rec["T"], rec["s"]
        call = f"cosine_beta_schedule({T}" + (f", s={s})" if s is not None else ")")
        if rec.get("error"):
            fail(f"{call} raised an error", expected=f"a tensor of shape ({T},)", got=rec["error"], hint=formula)
        if rec["type"] != "torch.Tensor":
            fail(f"{call} must return a torch tensor", expected=f"torch.Tensor of shape ({T},)", got=rec["type"],
                 hint="build it with torch operations (torch.arange, torch.cos, torch.clamp)")
        shape = tuple(rec["shape"])
        if shape != (T,):
            hint = formula
            if shape == (T + 1,):
                hint = ("T + 1 values: the grid t = 0..T has T + 1 points of alpha_bar, but there are T betas, one "
                        "per step between neighbouring grid points (betas = 1 - ab[1:] / ab[:-1])")
            elif shape == (T - 1,):
                hint = ("T - 1 values: the grid must have T + 1 points, t = 0, 1, ..., T (torch.arange(T + 1)), "
                        "so that there are T betas")
            fail(f"{call} must return one beta per diffusion step", expected=f"shape ({T},)", got=f"shape {shape}",
                 hint=hint)
        if not rec["floating"]:
            fail(f"{call} must return floating-point betas", expected="float32 or float64", got=rec["dtype"],
                 hint="torch.arange(T + 1) gives integers: use dtype=torch.float64 (or divide by T as a float)")
        got = np.asarray(rec["values"], dtype=np.float64)
        ref = np.asarray(expected[name]["values"], dtype=np.float64)
        if not rec["finite"]:
            fail(f"{call} returned NaN or infinite betas", expected="finite values in (0, 0.999]", got="NaN/inf",
                 hint=formula)
        if np.all(np.diff(got) <= 1e-12) and got[0] > 0.5 and T > 1:
            fail(f"{call} returned a decreasing sequence starting near 1: that is alpha_bar, not the betas",
                 expected=list(ref[:4]), got=list(got[:4]),
                 hint="return betas[t] = 1 - alpha_bar(t + 1) / alpha_bar(t) (then clip), not alpha_bar itself")
        if got.max() > MAX_BETA + 1e-6:
            fail(f"{call}: the last beta is {got.max():.6g}, above 0.999: the schedule is not clipped",
                 expected=f"max(betas) <= {MAX_BETA}", got=got.max(),
                 hint="alpha_bar(T) = cos^2(pi / 2) = 0, so the last beta is 1 and sampling would divide by "
                      "sqrt(alpha_bar) = 0: clip with betas.clamp(max=0.999), as in the paper")
        if got.min() <= 0:
            fail(f"{call} has betas <= 0", expected="every beta in (0, 0.999]", got=got.min(), hint=formula)
        if allclose(got, ref, rtol=1e-4, atol=1e-6):
            continue
        # diagnoses of typical mistakes, from properties of the values
        if abs(got[-1] - ref[-1]) > 1e-6 and allclose(got[:-1], ref[:-1], rtol=1e-4, atol=1e-6):
            fail(f"{call}: all betas but the last are right; the last one must be clipped to 0.999",
                 expected=ref[-1], got=got[-1], hint="clip to at most 0.999 (max_beta of the paper), "
                                                     "e.g. betas.clamp(max=0.999) or torch.clip(betas, 0, 0.999)")
        if s is None and allclose(got, expected["no_offset"]["values"] if T == expected["no_offset"]["T"] else None,
                                  rtol=1e-4, atol=1e-6):
            fail(f"{call} gives the schedule without the offset s (s = 0)", expected=list(ref[:3]), got=list(got[:3]),
                 hint="f(t) = cos^2(((t / T + s) / (1 + s)) * pi / 2) with s = 0.008 by default: the small offset "
                      "keeps the first betas from being too small near t = 0")
        if s is not None and allclose(got, expected["same_T_default"]["values"], rtol=1e-4, atol=1e-6):
            fail(f"{call} returns the schedule for s = 0.008: the argument s is ignored",
                 expected=list(ref[:3]), got=list(got[:3]), hint="use the s you are given in f(t)")
        ab_got, ab_ref = _implied_alphas_cumprod(got), _implied_alphas_cumprod(ref)
        inner = slice(0, max(1, T - 2))  # away from the clipped end
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.log(ab_got[inner]) / np.log(ab_ref[inner])
        if np.all(np.isfinite(ratio)) and np.allclose(ratio, 0.5, rtol=2e-3, atol=2e-3):
            fail(f"{call}: the implied alpha_bar is the square root of the cosine schedule's: cos is not squared",
                 expected=list(ref[:3]), got=list(got[:3]), hint="f(t) = cos(...) ** 2, the square of the cosine")
        if T > 3 and np.allclose(np.diff(got[:-1]), np.diff(got[:-1]).mean(), rtol=1e-3, atol=1e-9):
            fail(f"{call} is a linear schedule (evenly spaced betas), not the cosine schedule",
                 expected=list(ref[:3]), got=list(got[:3]), hint=formula)
        k = int(np.argmax(~np.isclose(got, ref, rtol=1e-4, atol=1e-6)))
        fail(f"{call} gives the wrong betas (first difference at t = {k})", expected=f"{ref[k]:.6g} at t = {k}",
             got=f"{got[k]:.6g}", hint=formula)


# ====================================================================== q_sample

# case -> (B, D, T, seed). The square case (B == D) is where a missing trailing dimension
# broadcasts alpha_bar along the wrong axis without an error.
_Q_CASES: dict[str, dict[str, tuple[int, int, int, int]]] = {
    "visible": {"main": (6, 2, 20, 1), "square": (3, 3, 20, 2), "batch_of_one": (1, 4, 10, 3)},
    "hidden": {"main": (5, 3, 30, 11), "square": (4, 4, 12, 12), "batch_of_one": (1, 2, 25, 13),
               "one_action_dim": (7, 1, 15, 14)},
}


def _random_alphas_cumprod(T: int, rng: np.random.Generator) -> np.ndarray:
    """A decreasing alpha_bar in (0, 1) that is not the cosine schedule (the check's own)."""
    return np.cumprod(1.0 - rng.uniform(0.02, 0.25, size=T)).astype(np.float32)


def _q_inputs(B: int, D: int, T: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(probe_seed(seed))
    x0 = (rng.choice([-1.0, 1.0], size=(B, D)) * rng.uniform(0.3, 1.0, size=(B, D))).astype(np.float32)
    noise = (rng.choice([-1.0, 1.0], size=(B, D)) * rng.uniform(0.3, 1.5, size=(B, D))).astype(np.float32)
    t = rng.integers(0, T, size=B)
    if B > 2:
        t[0], t[1] = 0, T - 1
    return {"x0": x0, "noise": noise, "t": t.astype(np.int64), "ac": _random_alphas_cumprod(T, rng)}


def probe_q_sample(q_sample: Callable[..., Any], hidden: bool = False) -> dict[str, Any]:
    """Calls ``q_sample`` on seeded inputs, and with zero noise / zero x0 to read off its two coefficients."""
    data: dict[str, Any] = {}
    with isolated_rng(0):
        for name, (B, D, T, seed) in _Q_CASES["hidden" if hidden else "visible"].items():
            inp = _q_inputs(B, D, T, seed)
            x0, noise, ac = f32(inp["x0"]), f32(inp["noise"]), f32(inp["ac"])
            t = torch.from_numpy(inp["t"])
            kept = unchanged(x0, noise, t, ac)
            rec: dict[str, Any] = {"B": B, "D": D, "T": T, "inputs": plain(inp)}
            out, err = _call(q_sample, x0, t, noise, ac)
            rec["out"] = _tensor_record(out) if err is None else {"type": "error", "error": err}
            out0, err0 = _call(q_sample, x0, t, torch.zeros_like(noise), ac)
            rec["zero_noise"] = _tensor_record(out0) if err0 is None else {"type": "error", "error": err0}
            outn, errn = _call(q_sample, torch.zeros_like(x0), t, noise, ac)
            rec["zero_x0"] = _tensor_record(outn) if errn is None else {"type": "error", "error": errn}
            rec["inputs_unchanged"] = kept()
            data[name] = rec
    return data


def judge_q_sample(data: dict[str, Any], expected: dict[str, Any] | None, hidden: bool = False) -> None:
    """x_t = sqrt(alpha_bar[t]) x0 + sqrt(1 - alpha_bar[t]) noise, row by row."""
    require_expected(expected, "judge_q_sample")
    formula = "x_t = sqrt(ab) * x0 + sqrt(1 - ab) * noise with ab = alphas_cumprod[t].unsqueeze(-1), shape (B, 1)"
    for name, rec in data.items():
        B, D = rec["B"], rec["D"]
        what = f"q_sample on a batch of B={B}, D={D} ({name} case)"
        if rec["out"].get("error"):
            err = rec["out"]["error"]
            hint = formula
            if "size of tensor" in err or "must match" in err:
                hint = ("alphas_cumprod[t] has shape (B,), x0 has shape (B, D): add a trailing dimension "
                        "(alphas_cumprod[t].unsqueeze(-1) or [:, None]) so that it broadcasts over the action dims")
            fail(f"{what} raised an error", expected=f"a tensor of shape ({B}, {D})", got=err, hint=hint)
        _require_tensor(rec["out"], what, (B, D), formula)
        if not rec["inputs_unchanged"]:
            fail("q_sample changed its inputs in place", expected="x0, t, noise and alphas_cumprod unchanged",
                 got="modified", hint="build a new tensor; avoid x0.mul_(...), noise *= ...")
        got = np.asarray(rec["out"]["values"]).reshape(B, D)
        ref = np.asarray(expected[name]["out"]["values"]).reshape(B, D)
        if allclose(got, ref, rtol=1e-5, atol=1e-6):
            continue
        inp = rec["inputs"]
        x0, noise = np.asarray(inp["x0"]), np.asarray(inp["noise"])
        t, ac = np.asarray(inp["t"]), np.asarray(inp["ac"], dtype=np.float64)
        a = _coefficient(rec.get("zero_noise"), x0, B, D)   # what multiplies x0
        b = _coefficient(rec.get("zero_x0"), noise, B, D)   # what multiplies the noise
        ab = ac[t][:, None] * np.ones((1, D))
        ab_prev = ac[t - 1][:, None] * np.ones((1, D))  # alphas_cumprod[t - 1], wrapping round at t = 0 like Python
        if a is not None and b is not None:
            if D > 1 and B == D and np.allclose(a, np.sqrt(ac[t])[None, :], rtol=1e-4) and not np.allclose(a, np.sqrt(ab), rtol=1e-4):
                fail(f"{what}: alpha_bar is broadcast along the action dimension instead of the batch",
                     expected="row b scaled by sqrt(alphas_cumprod[t[b]])", got="column d scaled by sqrt(alphas_cumprod[t[d]])",
                     hint="alphas_cumprod[t] has shape (B,); with x0 of shape (B, D) it must become (B, 1): "
                          "alphas_cumprod[t].unsqueeze(-1)")
            if np.allclose(a, ab, rtol=1e-4) and np.allclose(b, 1 - ab, rtol=1e-4, atol=1e-7):
                fail(f"{what}: the coefficients are alpha_bar and 1 - alpha_bar, without square roots",
                     expected="sqrt(alpha_bar) and sqrt(1 - alpha_bar)", got="alpha_bar and 1 - alpha_bar",
                     hint="the variances add up to one: x_t = sqrt(ab) x0 + sqrt(1 - ab) noise")
            if np.allclose(a, np.sqrt(1 - ab), rtol=1e-4) and np.allclose(b, np.sqrt(ab), rtol=1e-4):
                fail(f"{what}: x0 and the noise have swapped coefficients",
                     expected="sqrt(alpha_bar) * x0 + sqrt(1 - alpha_bar) * noise",
                     got="sqrt(1 - alpha_bar) * x0 + sqrt(alpha_bar) * noise",
                     hint="at t = 0 alpha_bar is close to 1, so x_t must be close to x0")
            ab_prev1 = np.where(t[:, None] > 0, ab_prev, 1.0)
            if (np.allclose(a, np.sqrt(ab_prev), rtol=1e-4) or np.allclose(a, np.sqrt(ab_prev1), rtol=1e-4)) \
                    and not np.allclose(a, np.sqrt(ab), rtol=1e-4):
                fail(f"{what} uses alphas_cumprod[t - 1]: the timestep is off by one",
                     expected="alphas_cumprod[t]", got="alphas_cumprod[t - 1]",
                     hint="timesteps are 0-based: alphas_cumprod[t] is alpha_bar_t for t = 0..T-1")
            if np.allclose(a, np.sqrt(ab), rtol=1e-4) and np.allclose(b, 1 - np.sqrt(ab), rtol=1e-4, atol=1e-7):
                fail(f"{what}: the noise is scaled by 1 - sqrt(alpha_bar)", expected="sqrt(1 - alpha_bar)",
                     got="1 - sqrt(alpha_bar)", hint="the square root is over (1 - alpha_bar): (1 - ab).sqrt()")
            if np.allclose(a, 1.0) or np.allclose(b, 1.0):
                fail(f"{what}: x0 or the noise is not scaled at all", expected="sqrt(ab) * x0 + sqrt(1 - ab) * noise",
                     got="a coefficient of 1", hint=formula)
        k = np.unravel_index(int(np.argmax(np.abs(got - ref))), got.shape)
        fail(f"{what} gives the wrong x_t (row {k[0]}, t = {int(t[k[0]])})", expected=f"{ref[k]:.6g}",
             got=f"{got[k]:.6g}", hint=formula)


def _coefficient(rec: dict[str, Any] | None, base: np.ndarray, B: int, D: int) -> np.ndarray | None:
    if not rec or rec.get("type") != "torch.Tensor" or tuple(rec.get("shape", ())) != (B, D):
        return None
    return np.asarray(rec["values"]).reshape(B, D) / base


# ====================================================================== diffusion_loss


class _ProbeEps(nn.Module):
    """The check's own epsilon-model ``(obs (B, O), x_t (B, D), t (B,)) -> (B, D)``, weights from a
    NumPy seed; it records what it is called with and what it returned."""

    def __init__(self, obs_dim: int, act_dim: int, T: int, seed: int, hidden: int = 16):
        super().__init__()
        self.l1 = nn.Linear(obs_dim + act_dim + 1, hidden)
        self.l2 = nn.Linear(hidden, act_dim)
        self.T = T
        seeded_parameters(self, seed, std=0.5)
        self.calls: list[dict[str, Any]] = []

    def forward(self, obs: torch.Tensor, x_t: torch.Tensor, t: Any) -> torch.Tensor:
        t_in = t
        t = torch.as_tensor(t)
        rec: dict[str, Any] = {"t_type": type_name(t_in), "t_shape": list(t.shape), "t_dtype": str(t.dtype),
                               "x_shape": list(x_t.shape), "obs_shape": list(obs.shape),
                               "t": plain(t.detach().reshape(-1).double()), "x": plain(x_t.detach().double())}
        if t.ndim == 0:
            t = t.expand(x_t.shape[0])
        out = self.l2(torch.tanh(self.l1(torch.cat([obs, x_t, t.float()[:, None] / self.T], dim=-1))))
        rec["out"] = plain(out.detach().double())
        self.calls.append(rec)
        return out


_LOSS_CASES: dict[str, dict[str, Any]] = {
    "visible": {"B": 400, "O": 3, "D": 2, "T": 20, "seed": 5, "gen_seeds": (1, 2)},
    "hidden": {"B": 360, "O": 2, "D": 3, "T": 16, "seed": 6, "gen_seeds": (3, 4)},
}


def _loss_inputs(case: dict[str, Any]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    rng = np.random.default_rng(probe_seed(case["seed"] + 100))
    obs = f32(rng.normal(size=(case["B"], case["O"])))
    act = f32(rng.uniform(-1.0, 1.0, size=(case["B"], case["D"])))
    ac = f32(np.linspace(0.98, 0.02, case["T"]))  # strictly inside (0, 1): eps is recoverable from x_t
    return obs, act, ac


def _run_loss(diffusion_loss: Callable[..., Any], case: dict[str, Any], gen_seed: int, global_seed: int) -> dict[str, Any]:
    obs, act, ac = _loss_inputs(case)
    model = _ProbeEps(case["O"], case["D"], case["T"], case["seed"])
    return probe_loss(diffusion_loss, model, (obs, act, ac), torch.Generator().manual_seed(probe_seed(gen_seed)),
                      global_seed)


def probe_diffusion_loss(diffusion_loss: Callable[..., Any], hidden: bool = False) -> dict[str, Any]:
    """Runs the loss with the check's recording model; again with the same generator seed under another
    global seed (must not change), and with another generator seed (must change)."""
    case = _LOSS_CASES["hidden" if hidden else "visible"]
    seed_a, seed_b = case["gen_seeds"]
    with isolated_rng(0):  # the check's model draws its default init from the global RNG
        main = _run_loss(diffusion_loss, case, seed_a, global_seed=10)
        repeat = _run_loss(diffusion_loss, case, seed_a, global_seed=11)
        other = _run_loss(diffusion_loss, case, seed_b, global_seed=10)
    obs, act, ac = _loss_inputs(case)
    return {"case": {k: v for k, v in case.items() if k != "gen_seeds"}, "act": plain(act), "ac": plain(ac),
            "main": main, "repeat_value": repeat.get("value"), "other_value": other.get("value")}


def judge_diffusion_loss(data: dict[str, Any], expected: dict[str, Any] | None, hidden: bool = False) -> None:
    """A scalar on the graph; the model sees (obs, x_t, t) with x_t = q_sample(act, t, eps); the value is
    mean_b sum_d (eps_model(...) - eps)^2; t uniform on 0..T-1 and eps standard normal, both from the generator."""
    require_expected(expected, "judge_diffusion_loss")
    c, main = data["case"], data["main"]
    B, D, T = c["B"], c["D"], c["T"]
    how = ("t = torch.randint(0, T, (B,), generator=generator), then noise = torch.randn(act.shape, "
           "generator=generator); x_t = q_sample(act, t, noise, alphas_cumprod); "
           "loss = ((eps_model(obs, x_t, t) - noise) ** 2).sum(-1).mean()")
    if main["type"] == "error":
        _explain_loss_error(main, B, D, T, how)
    if main["type"] != "torch.Tensor":
        fail("diffusion_loss must return a torch tensor (a scalar, so that loss.backward() works)",
             expected="torch.Tensor of shape ()", got=main["type"], hint="no .item() or float() on the loss")
    if main["shape"] != []:
        fail(f"diffusion_loss must return a scalar (0-dim) tensor for a batch of B={B}",
             expected="shape ()", got=f"shape {tuple(main['shape'])}",
             hint="sum the squared error over the action dimensions, then .mean() over the batch")
    call = main["call"]
    if call is None:
        fail("diffusion_loss never called eps_model", expected="one call eps_model(obs, x_t, t)", got="no call",
             hint=how)
    if not main["requires_grad"] or not any(main.get("grads") or []):
        fail("the loss is not connected to the model's parameters, so loss.backward() cannot train it",
             expected="requires_grad=True, gradients in every layer", got=f"requires_grad={main['requires_grad']}",
             hint="compute the loss from eps_model(obs, x_t, t) with torch operations; no .detach() or .item()")
    if not main["inputs_unchanged"]:
        fail("diffusion_loss changed its inputs in place", expected="obs, act and alphas_cumprod unchanged",
             got="modified", hint="build new tensors instead of act.add_(...) or act += ...")
    if tuple(call["x_shape"]) != (B, D) or tuple(call["obs_shape"])[:1] != (B,):
        fail("eps_model must be called on the whole batch: obs (B, O), x_t (B, D), t (B,)",
             expected=f"x_t of shape ({B}, {D})", got=f"x_t of shape {tuple(call['x_shape'])}", hint=how)
    t = np.asarray(call["t"], dtype=np.float64)
    if t.size == 1 or len(set(t.tolist())) == 1:
        fail("diffusion_loss uses one timestep for the whole batch", expected=f"B={B} timesteps, one per sample",
             got=f"t = {t[0]:g} for every sample",
             hint="draw a timestep per sample: t = torch.randint(0, T, (B,), generator=generator)")
    if "int" not in call["t_dtype"]:
        fail("the timesteps passed to eps_model must be integers (they index alphas_cumprod)",
             expected="an int64 tensor of shape (B,)", got=call["t_dtype"],
             hint="torch.randint(0, T, (B,), generator=generator) gives int64 timesteps")
    if t.min() < 0 or t.max() > T - 1:
        fail(f"timesteps must lie in 0..T-1 = 0..{T - 1}", expected=f"0 <= t <= {T - 1}",
             got=f"t from {t.min():g} to {t.max():g}", hint="torch.randint(0, T, ...) draws from 0..T-1")
    if t.min() > 0:
        fail(f"no sample got t = 0 among B={B}: the timesteps seem to be drawn from 1..T-1 (or 1..T)",
             expected="t uniform on 0..T-1", got=f"smallest t = {t.min():g}",
             hint="timesteps are 0-based: alphas_cumprod[0] is the first noise level; torch.randint(0, T, (B,))")
    counts = np.bincount(t.astype(int), minlength=T)
    chi2 = float(((counts - B / T) ** 2 / (B / T)).sum())
    if chi2 > T - 1 + 6 * math.sqrt(2 * (T - 1)):  # far beyond chi-square(T-1) noise
        fail("the timesteps are not uniform on 0..T-1", expected="each timestep about equally often",
             got=f"counts {counts.tolist()}", hint="torch.randint(0, T, (B,), generator=generator)")
    x = np.asarray(call["x"], dtype=np.float64)
    act = np.asarray(data["act"], dtype=np.float64)
    ac = np.asarray(data["ac"], dtype=np.float64)
    if np.allclose(x, act, atol=1e-6):
        fail("eps_model is given the clean actions, not the noised ones",
             expected="eps_model(obs, x_t, t) with x_t = q_sample(act, t, noise, alphas_cumprod)", got="eps_model(obs, act, t)",
             hint="noise the actions first; the network learns to tell the noise back from x_t")
    ab = ac[t.astype(int)][:, None]
    eps = (x - np.sqrt(ab) * act) / np.sqrt(1 - ab)  # the noise that x_t carries
    pred = np.asarray(call["out"], dtype=np.float64)
    m, v = float(eps.mean()), float(eps.var())
    n = eps.size
    if abs(m) > 5 / math.sqrt(n) or not (1 - 6 * math.sqrt(2 / n) < v < 1 + 6 * math.sqrt(2 / n)):
        hint = "draw noise = torch.randn(act.shape, generator=generator) (standard normal), and noise x0 with q_sample"
        if abs(m - 0.5) < 0.05 and abs(v - 1 / 12) < 0.02:
            hint = "the noise looks uniform on [0, 1] (torch.rand): use torch.randn for standard normal noise"
        fail("the noise in x_t is not standard normal (or x_t is not q_sample(act, t, noise))",
             expected="mean 0, variance 1", got=f"mean {m:.3f}, variance {v:.3f}", hint=hint)
    value = main["value"]
    want = float(((pred - eps) ** 2).sum(-1).mean())
    if not close(value, want, rtol=1e-4, atol=1e-6):
        hint = "the loss is the squared error between the predicted and the true noise, summed over the action dims and averaged over the batch"
        if close(value, want / D, rtol=1e-4):
            hint = "your value is 1/D of the expected one: you averaged over all B*D elements; sum over the action dims, average over the batch"
        elif close(value, want * B, rtol=1e-4):
            hint = "your value is B times the expected one: you summed over the batch; average over it"
        elif close(value, float(((pred - act) ** 2).sum(-1).mean()), rtol=1e-4):
            hint = "you compare the prediction with the clean action; the network predicts the noise: compare with noise"
        elif close(value, float(((pred - x) ** 2).sum(-1).mean()), rtol=1e-4):
            hint = "you compare the prediction with x_t; the target is the noise you drew"
        fail("diffusion_loss is not the epsilon-MSE of the noise x_t carries",
             expected=f"mean_b sum_d (eps_model(obs, x_t, t) - noise)^2 = {want:.6g}", got=value, hint=hint)
    if not close(data["repeat_value"], value, rtol=1e-6, atol=1e-9):
        fail("diffusion_loss draws from torch's global random generator: the same generator seed gave another loss",
             expected=value, got=data["repeat_value"],
             hint="draw t and the noise with generator=generator (torch.randint(..., generator=generator), "
                  "torch.randn(..., generator=generator))")
    if close(data["other_value"], value, rtol=1e-9, atol=0.0):
        fail("generators with different seeds gave exactly the same loss: the generator is not used",
             expected="another loss for another seed", got=data["other_value"],
             hint="pass generator=generator to torch.randint and torch.randn")
    ref = expected["main"]["value"]
    if not close(value, ref, rtol=1e-4, atol=1e-6):
        fail("diffusion_loss is an epsilon-MSE, but not for the t and noise the reference draws from the same generator",
             expected=ref, got=value, hint="draw in this order: " + how)


def _explain_loss_error(main: dict[str, Any], B: int, D: int, T: int, how: str) -> None:
    """Fail with what the exception of a student's diffusion_loss most likely means."""
    err, where = main["error"], main.get("where")
    at = f" at {where}" if where else ""
    call = main.get("call")
    hint = how
    if "size of tensor" in err or "must match" in err or "shape" in err:
        if call is None:
            hint = (f"the shapes before eps_model do not fit: t is (B,) = ({B},), act and noise are (B, D) = ({B}, {D}); "
                    "alphas_cumprod[t] is (B,) too and needs a trailing dimension ([:, None]) to scale a (B, D) "
                    "tensor; q_sample(act, t, noise, alphas_cumprod) does that for you")
        else:
            hint = (f"eps_model returns (B, D) = ({B}, {D}): compare it with the noise of shape (B, D), "
                    "then .sum(-1).mean()")
    elif "index" in err.lower() and "out of" in err:
        hint = f"timesteps index alphas_cumprod of length T = {T}: draw them from 0..T-1 with torch.randint(0, T, (B,))"
    elif "dtype" in err or "Long" in err or "Float" in err or "tensors used as indices" in err:
        hint = "timesteps must be int64 (torch.randint gives them), the noise float32 like act (torch.randn)"
    fail(f"diffusion_loss raised {err.split(':')[0]}{at}", expected="a scalar tensor (the epsilon-MSE)",
         got=err, hint=hint)


# ====================================================================== ddpm_step


class _LinearEps:
    """A fixed smooth epsilon-model of the check: eps = tanh(x W + obs V + c t / T); records the t it is given."""

    def __init__(self, obs_dim: int, act_dim: int, T: int, seed: int):
        rng = np.random.default_rng(probe_seed(seed))
        self.W = f32(rng.normal(0, 0.8, size=(act_dim, act_dim)))
        self.V = f32(rng.normal(0, 0.8, size=(obs_dim, act_dim)))
        self.c = f32(rng.normal(0, 1.0, size=(act_dim,)))
        self.T = T
        self.calls: list[list[float]] = []
        self.t_kinds: list[dict[str, Any]] = []  # what t was: its type, dtype and shape
        self.outs: list[Any] = []

    def __call__(self, obs: torch.Tensor, x_t: torch.Tensor, t: Any) -> torch.Tensor:
        self.t_kinds.append({"type": type_name(t), "dtype": str(t.dtype).replace("torch.", "") if isinstance(t, torch.Tensor)
                             else None, "shape": list(t.shape) if isinstance(t, torch.Tensor) else None})
        t = torch.as_tensor(t)
        self.calls.append(plain(t.reshape(-1).double()))
        if t.ndim == 0:
            t = t.expand(x_t.shape[0])
        out = torch.tanh(x_t @ self.W + obs @ self.V + self.c * t.float()[:, None] / self.T)
        self.outs.append(plain(out.double()))
        return out


_STEP_CASES: dict[str, dict[str, Any]] = {
    "visible": {"B": 5, "O": 3, "D": 2, "T": 20, "seed": 7, "ts": (19, 10, 1, 0)},
    "hidden": {"B": 4, "O": 2, "D": 3, "T": 12, "seed": 8, "ts": (11, 6, 1, 0)},
}


def _step_inputs(case: dict[str, Any]) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(probe_seed(case["seed"]))
    T = case["T"]
    betas = np.sort(rng.uniform(0.01, 0.3, size=T)).astype(np.float32)
    return {"obs": rng.normal(size=(case["B"], case["O"])).astype(np.float32),
            "x": rng.normal(size=(case["B"], case["D"])).astype(np.float32),
            "z": (rng.choice([-1.0, 1.0], size=(case["B"], case["D"])) * rng.uniform(0.5, 1.5, size=(case["B"], case["D"]))).astype(np.float32),
            "betas": betas, "ac": np.cumprod(1.0 - betas.astype(np.float64)).astype(np.float32)}


def probe_ddpm_step(ddpm_step: Callable[..., Any], hidden: bool = False) -> dict[str, Any]:
    """Calls ``ddpm_step`` at several t with zero noise (the posterior mean) and with a known noise
    (mean + std * noise), and once with alphas passed where alphas_cumprod belongs (for diagnosis)."""
    case = _STEP_CASES["hidden" if hidden else "visible"]
    inp = _step_inputs(case)
    obs, x, z, betas, ac = (f32(inp[k]) for k in ("obs", "x", "z", "betas", "ac"))
    data: dict[str, Any] = {"case": {k: v for k, v in case.items() if k != "ts"}, "betas": plain(inp["betas"]),
                            "ac": plain(inp["ac"]), "z": plain(inp["z"]), "steps": {}}
    with isolated_rng(0):
        for t in case["ts"]:
            model = _LinearEps(case["O"], case["D"], case["T"], case["seed"])
            kept = unchanged(obs, x, z, betas, ac)
            mean, err0 = _call(ddpm_step, model, obs, x, t, betas, ac, torch.zeros_like(z))
            noisy, err1 = _call(ddpm_step, model, obs, x, t, betas, ac, z)
            alt, _ = _call(ddpm_step, _LinearEps(case["O"], case["D"], case["T"], case["seed"]), obs, x, t, betas,
                           1.0 - betas, torch.zeros_like(z))
            data["steps"][str(t)] = {
                "t": t,
                "mean": _tensor_record(mean) if err0 is None else {"type": "error", "error": err0},
                "noisy": _tensor_record(noisy) if err1 is None else {"type": "error", "error": err1},
                "mean_with_alphas": _tensor_record(alt) if isinstance(alt, torch.Tensor) else {"type": "none"},
                "model_t": model.calls[0] if model.calls else None,
                "model_t_kind": model.t_kinds[0] if model.t_kinds else None,
                "n_model_calls": len(model.calls),
                "inputs_unchanged": kept(),
            }
    return data


def judge_ddpm_step(data: dict[str, Any], expected: dict[str, Any] | None, hidden: bool = False) -> None:
    """Mean (x_t - beta_t / sqrt(1 - ab_t) eps) / sqrt(alpha_t), std sqrt(beta~_t), no noise at t = 0."""
    require_expected(expected, "judge_ddpm_step")
    c = data["case"]
    B, D = c["B"], c["D"]
    betas, ac = np.asarray(data["betas"], dtype=np.float64), np.asarray(data["ac"], dtype=np.float64)
    z = np.asarray(data["z"], dtype=np.float64)
    mean_formula = ("mean = (x_t - betas[t] / sqrt(1 - alphas_cumprod[t]) * eps) / sqrt(1 - betas[t]) "
                    "with eps = eps_model(obs, x_t, t)")
    var_formula = ("variance = (1 - ab_prev) / (1 - alphas_cumprod[t]) * betas[t], ab_prev = alphas_cumprod[t - 1] "
                   "(1 for t = 0); x_{t-1} = mean + sqrt(variance) * noise, and just the mean at t = 0")
    for key, rec in data["steps"].items():
        t = rec["t"]
        what = f"ddpm_step at t = {t} (B={B}, D={D})"
        _require_tensor(rec["mean"], what, (B, D), mean_formula)
        _require_tensor(rec["noisy"], what, (B, D), var_formula)
        if not rec["inputs_unchanged"]:
            fail("ddpm_step changed its inputs in place", expected="x_t, noise, betas and alphas_cumprod unchanged",
                 got="modified", hint="build new tensors; avoid x_t -= ... or noise.mul_(...)")
        if rec["n_model_calls"] < 1:
            fail(f"{what} never called eps_model", expected="eps = eps_model(obs, x_t, t)", got="no call",
                 hint=mean_formula)
        mt = np.asarray(rec["model_t"], dtype=np.float64)
        if not np.all(mt == t):
            fail(f"{what}: eps_model was called with the wrong timestep", expected=f"t = {t} (for every row)",
                 got=f"t = {sorted(set(mt.tolist()))}", hint="call eps_model(obs, x_t, t_batch) with "
                 "t_batch = torch.full((B,), t, dtype=torch.long)")
        kind = rec.get("model_t_kind") or {}
        if kind.get("type") != "torch.Tensor" or kind.get("dtype") != "int64" or kind.get("shape") != [B]:
            got = (f"{kind.get('type')} (not a tensor)" if kind.get("type") != "torch.Tensor" else
                   f"a tensor of dtype {kind.get('dtype')} and shape {tuple(kind.get('shape') or ())}")
            fail(f"{what}: eps_model must get the timestep as an int64 tensor with one entry per row",
                 expected=f"t_batch: an int64 (torch.long) tensor of shape ({B},), all {t}", got=got,
                 hint="t_batch = torch.full((B,), t, dtype=torch.long): a network embeds integer timesteps "
                      "(an index into its table), per row")
        exp = expected["steps"][key]
        mean = np.asarray(rec["mean"]["values"]).reshape(B, D)
        noisy = np.asarray(rec["noisy"]["values"]).reshape(B, D)
        ref_mean = np.asarray(exp["mean"]["values"]).reshape(B, D)
        ref_noisy = np.asarray(exp["noisy"]["values"]).reshape(B, D)
        std = (noisy - mean) / z
        ref_std = (ref_noisy - ref_mean) / z
        if t == 0:
            if not np.allclose(noisy, mean, atol=1e-6):
                hint = "at t = 0 return the mean: the last step adds no noise"
                s = float(np.median(std))
                wrapped = (1 - ac[-1]) / (1 - ac[0]) * betas[0]  # with alphas_cumprod[-1] for alpha_bar_{t-1}
                if abs(s - 1.0) < 0.02 or abs(s ** 2 - wrapped) <= 1e-3 * wrapped:
                    hint = ("the noise has std 1 at t = 0: alphas_cumprod[t - 1] with t = 0 is alphas_cumprod[-1], the "
                            "LAST element (Python wraps around); alpha_bar before the first step is 1")
                elif abs(s ** 2 - betas[0]) < 1e-4 * max(betas[0], 1e-6) + 1e-7:
                    hint = "you add noise with variance beta_0 at t = 0; the last step returns the mean only"
                fail(f"{what} adds noise at the last step (t = 0)", expected="x_{-1} = the mean, whatever the noise",
                     got=f"noise scaled by {s:.4g}", hint=hint)
        if not np.allclose(mean, ref_mean, rtol=1e-4, atol=1e-5):
            hint = mean_formula
            ref_alt = (expected["steps"][key].get("mean_with_alphas") or {}).get("values")
            if ref_alt is not None and allclose(mean, np.asarray(ref_alt).reshape(B, D), rtol=1e-4, atol=1e-5):
                hint = ("your mean is the reference's mean with alphas (1 - betas) in place of alphas_cumprod: "
                        "use the cumulative products alphas_cumprod[t] for alpha_bar_t")
            elif np.allclose(mean, ref_mean * np.sqrt(1 - betas[t]), rtol=1e-4, atol=1e-5):
                hint = "the mean lacks the factor 1 / sqrt(alpha_t) = 1 / sqrt(1 - betas[t])"
            k = np.unravel_index(int(np.argmax(np.abs(mean - ref_mean))), mean.shape)
            fail(f"{what}: wrong posterior mean (with zero noise the step must return the mean)",
                 expected=f"{ref_mean[k]:.6g} at row {k[0]}", got=f"{mean[k]:.6g}", hint=hint)
        if t > 0 and not np.allclose(std, ref_std, rtol=1e-3, atol=1e-5):
            s = float(np.median(std))
            r = float(np.median(ref_std))
            hint = var_formula
            if abs(s ** 2 - betas[t]) <= 1e-3 * betas[t]:
                hint = ("your noise has variance beta_t (Ho et al.'s other choice); this exercise uses the posterior "
                        "variance beta~_t = (1 - ab_prev) / (1 - ab_t) * beta_t of q(x_{t-1} | x_t, x_0)")
            elif abs(s - r ** 2) <= 1e-3 * r ** 2:
                hint = "you scale the noise by the variance; scale it by the standard deviation sqrt(variance)"
            elif t > 0 and abs(s ** 2 - (1 - ac[t]) / (1 - ac[t - 1]) * betas[t]) <= 1e-3 * s ** 2:
                hint = "the ratio is upside down: beta~_t = (1 - ab_{t-1}) / (1 - ab_t) * beta_t"
            fail(f"{what}: wrong posterior standard deviation", expected=f"noise scaled by {r:.5g}",
                 got=f"noise scaled by {s:.5g}", hint=hint)
        if not np.allclose(noisy, ref_noisy, rtol=1e-4, atol=1e-5):
            fail(f"{what}: the noisy step is wrong", expected=list(ref_noisy.reshape(-1)[:4]),
                 got=list(noisy.reshape(-1)[:4]), hint=var_formula)


# ====================================================================== samplers: the exact predictor


class MixtureEps:
    """The exact noise predictor of a known Gaussian-mixture action distribution.

    Data: ``x0 | obs ~ sum_k w_k N(mu_k + obs[:, :D], sigma_k^2 I)``. Noised with
    ``alpha_bar_t`` it is the mixture with means ``sqrt(ab) (mu_k + shift)`` and
    variances ``v_k = ab sigma_k^2 + 1 - ab``, whose score is
    ``sum_k r_k(x) (m_k - x) / v_k`` (``r_k``: the responsibilities), and
    ``eps*(x, t) = -sqrt(1 - ab_t) * score``. Called as ``model(obs, x_t, t)``;
    records the timesteps it is called with.
    """

    def __init__(self, weights: list[float], means: list[list[float]], std: float, alphas_cumprod: np.ndarray):
        self.w = torch.tensor(weights, dtype=torch.float64)
        self.mu = torch.tensor(means, dtype=torch.float64)  # (K, D)
        self.std = float(std)
        self.ac = torch.as_tensor(np.asarray(alphas_cumprod, dtype=np.float64))
        self.calls: list[dict[str, Any]] = []
        self.first_x: Any = None

    def __call__(self, obs: torch.Tensor, x_t: torch.Tensor, t: Any) -> torch.Tensor:
        t = torch.as_tensor(t)
        flat = t.reshape(-1)
        self.calls.append({"t": float(flat[0]) if flat.numel() else None,
                           "same_t": bool(flat.numel() and torch.all(flat == flat[0])),
                           "integer": not t.is_floating_point()})
        if self.first_x is None:
            self.first_x = x_t.detach().double().clone()
        B, D = x_t.shape
        if t.ndim == 0:
            t = t.expand(B)
        ab = self.ac[t.long().clamp(0, len(self.ac) - 1)][:, None, None]  # (B, 1, 1)
        centre = ab.sqrt() * (self.mu[None] + obs[:, None, :D].double())  # (B, K, D)
        var = ab * self.std ** 2 + (1 - ab)  # (B, 1, 1)
        diff = x_t.double()[:, None] - centre  # (B, K, D)
        logp = torch.log(self.w)[None] - 0.5 * (diff ** 2 / var).sum(-1)  # (B, K): equal variances cancel
        r = torch.softmax(logp, dim=1)[..., None]
        score = -(r * diff / var).sum(1)  # (B, D)
        return (-(1 - ab[:, 0]).sqrt() * score).to(x_t.dtype)


def _logsnr_schedule(T: int, hi: float = 7.0, lo: float = -10.0) -> tuple[np.ndarray, np.ndarray]:
    """The probes' schedule (not the cosine one): log(ab / (1 - ab)) linear from ``hi`` to ``lo``."""
    ab = 1.0 / (1.0 + np.exp(-np.linspace(hi, lo, T)))
    betas = (1.0 - ab / np.concatenate([[1.0], ab[:-1]])).astype(np.float32)
    return betas, np.cumprod(1.0 - betas.astype(np.float64)).astype(np.float32)


_MIXTURES: dict[str, dict[str, Any]] = {
    "visible": {"weights": [0.5, 0.3, 0.2], "means": [[-0.6, 0.4], [0.6, 0.4], [0.0, -0.6]], "std": 0.1,
                "B": 2000, "O": 3, "T": 50, "ddim_steps": 10, "seed": 21, "gen_seeds": (1, 2)},
    "hidden": {"weights": [0.3, 0.7], "means": [[0.5, -0.5], [-0.5, 0.5]], "std": 0.12,
               "B": 1600, "O": 2, "T": 40, "ddim_steps": 8, "seed": 22, "gen_seeds": (3, 4)},
}
WEIGHT_TOL = 0.045   # |weight - true weight| (binomial sd at B=1600 and w=0.5: 0.0125)
MEAN_TOL = 0.04      # |component mean - true mean| per coordinate (reference: <= 0.02 with all steps)
STD_RATIO = (0.9, 1.1)     # component spread / the reference sampler's spread on the same problem (variance
                           # beta_t instead of the posterior's gives 1.16-1.18)
FAR = 0.4            # a sample farther than this from every mean lands between the modes


def _sampler_obs(mix: dict[str, Any]) -> torch.Tensor:
    rng = np.random.default_rng(probe_seed(mix["seed"]))
    return f32(rng.uniform(-0.3, 0.3, size=(mix["B"], mix["O"])))


def _sample_stats(out: Any, obs: torch.Tensor, mix: dict[str, Any]) -> dict[str, Any]:
    B, D = obs.shape[0], len(mix["means"][0])
    rec = _tensor_record(out, limit=8 * D)
    if rec["type"] != "torch.Tensor" or tuple(rec["shape"]) != (B, D) or not rec.get("finite"):
        return rec
    x = out.detach().double() - obs[:, :D].double()  # (B, D), centred on the unshifted mixture
    mu = torch.tensor(mix["means"], dtype=torch.float64)
    dist = torch.cdist(x, mu)  # (B, K)
    k = dist.argmin(1)
    K = len(mix["weights"])
    rec["weights"] = [float((k == j).double().mean()) for j in range(K)]
    rec["means"] = [plain(x[k == j].mean(0)) if bool((k == j).any()) else None for j in range(K)]
    rec["stds"] = [float(x[k == j].std(0).mean()) if int((k == j).sum()) > 2 else None for j in range(K)]
    rec["far"] = float((dist.min(1).values > FAR).double().mean())
    return rec


def _run_sampler(fn: Callable[..., Any], mix: dict[str, Any], gen_seed: int, global_seed: int, kind: str,
                 n_steps: int | None = None, eta: float | None = None) -> dict[str, Any]:
    """One sampler call on the exact predictor of ``mix``; ``eta`` is passed (as a keyword) only when given, so
    the DDIM check proper calls ``ddim_sample`` as the contract did before eta existed."""
    T = mix["T"]
    betas, ac = _logsnr_schedule(T)
    model = MixtureEps(mix["weights"], mix["means"], mix["std"], ac)
    obs = _sampler_obs(mix)
    D = len(mix["means"][0])
    b, a = f32(betas), f32(ac)
    kept = unchanged(obs, b, a)
    gen = torch.Generator().manual_seed(gen_seed)
    with isolated_rng(global_seed):
        if kind == "ddpm":
            out = fn(model, obs, D, b, gen)
        elif eta is None:
            out = fn(model, obs, D, a, n_steps, gen)
        else:
            out = fn(model, obs, D, a, n_steps, gen, eta=eta)
    rec = _sample_stats(out, obs, mix)
    if eta is not None:
        rec["n_draws"] = _n_draws(gen, gen_seed, (obs.shape[0], D), n_steps + 2)
    one_draw = torch.Generator().manual_seed(gen_seed)
    torch.randn((obs.shape[0], D), generator=one_draw)
    rec["one_draw_only"] = bool(torch.equal(gen.get_state(), one_draw.get_state()))
    rec["generator_used"] = not bool(torch.equal(gen.get_state(), torch.Generator().manual_seed(gen_seed).get_state()))
    rec["calls"] = [c["t"] for c in model.calls]
    rec["same_t"] = all(c["same_t"] for c in model.calls)
    rec["integer_t"] = all(c["integer"] for c in model.calls)
    rec["first_x"] = plain(model.first_x[:8].reshape(-1)) if model.first_x is not None else None
    rec["inputs_unchanged"] = kept()
    return rec


def probe_ddpm_sample(ddpm_sample: Callable[..., Any], hidden: bool = False) -> dict[str, Any]:
    """Samples with the exact predictor of a known mixture; again with the same generator seed under
    another global seed, and with another generator seed."""
    mix = _MIXTURES["hidden" if hidden else "visible"]
    seed_a, seed_b = mix["gen_seeds"]
    main = _run_sampler(ddpm_sample, mix, seed_a, 10, "ddpm")
    repeat = _run_sampler(ddpm_sample, mix, seed_a, 11, "ddpm")
    other = _run_sampler(ddpm_sample, mix, seed_b, 10, "ddpm")
    return {"mixture": {k: v for k, v in mix.items() if k != "gen_seeds"}, "main": main,
            "repeat_values": repeat.get("values"), "other_values": other.get("values")}


# a mixture with modes beyond +-1, as the kit's standardised actions have: x0_hat leaves [-1, 1] there, so a
# sampler that clips x0_hat (an image-diffusion habit this contract does not have) cannot recover it
_DDIM_WIDE: dict[str, dict[str, Any]] = {
    "visible": {"weights": [0.5, 0.5], "means": [[-1.6, 1.3], [1.5, -1.7]], "std": 0.2, "B": 1600, "O": 2, "T": 50,
                "seed": 23},
    "hidden": {"weights": [0.4, 0.6], "means": [[1.8, 1.4], [-1.4, -1.9]], "std": 0.25, "B": 1600, "O": 2, "T": 40,
               "seed": 24},
}


def probe_ddim_sample(ddim_sample: Callable[..., Any], hidden: bool = False) -> dict[str, Any]:
    """DDIM with the exact predictor: all T steps (must recover the mixture), the notebook's strided
    ``ddim_steps`` (against the reference's result), 2 steps (the timesteps it visits), repeats; and all T steps
    on a mixture whose modes lie beyond +-1 (``wide``: unclipped, x0_hat leaves [-1, 1])."""
    mix = _MIXTURES["hidden" if hidden else "visible"]
    seed_a, seed_b = mix["gen_seeds"]
    T, n = mix["T"], mix["ddim_steps"]
    full = _run_sampler(ddim_sample, mix, seed_a, 10, "ddim", T)
    strided = _run_sampler(ddim_sample, mix, seed_a, 10, "ddim", n)
    repeat = _run_sampler(ddim_sample, mix, seed_a, 11, "ddim", n)
    other = _run_sampler(ddim_sample, mix, seed_b, 10, "ddim", n)
    two = _run_sampler(ddim_sample, {**mix, "B": 8}, seed_a, 10, "ddim", 2)
    wide_mix = _DDIM_WIDE["hidden" if hidden else "visible"]
    wide = _run_sampler(ddim_sample, wide_mix, seed_a, 10, "ddim", wide_mix["T"])
    return {"mixture": {k: v for k, v in mix.items() if k != "gen_seeds"}, "full": full, "strided": strided,
            "wide": {"mixture": wide_mix, **wide},
            "two_steps": {"calls": two["calls"], "type": two["type"], "shape": two.get("shape")},
            "repeat_values": repeat.get("values"), "other_values": other.get("values")}


def _judge_recovery(rec: dict[str, Any], mix: dict[str, Any], what: str, ref: dict[str, Any] | None,
                    against_truth: bool, hint: str) -> None:
    """Weights and means against the true mixture (or, for a strided DDIM, against the reference's
    samples), spread against the reference's spread."""
    K = len(mix["weights"])
    truth_w, truth_mu = mix["weights"], mix["means"]
    ref_w = truth_w if against_truth or ref is None else ref["weights"]
    ref_mu = truth_mu if against_truth or ref is None else ref["means"]
    far = rec["far"]
    ref_far = ref["far"] if ref else 0.0
    if far > ref_far + 0.03 and far > 0.05:
        fail(f"{what}: {far:.0%} of the samples land between the modes of the mixture (reference: {ref_far:.0%})",
             expected=f"samples near the modes {truth_mu}", got=f"{far:.0%} farther than {FAR} from every mode",
             hint=hint)
    judge_recovery(rec, ref_w, ref_mu, what, hint, WEIGHT_TOL, MEAN_TOL)
    if ref is not None:
        for j in range(K):
            s, r = rec["stds"][j], ref["stds"][j]
            if s is None or r is None or not (STD_RATIO[0] * r <= s <= STD_RATIO[1] * r):
                fail(f"{what}: the samples have the wrong spread around the mixture's means (component {j})",
                     expected=f"std {r:.4f} (the reference sampler's; the true component std is {mix['std']})",
                     got=f"std {s if s is None else round(s, 4)}", hint=hint)


def _judge_sampler_basics(rec: dict[str, Any], mix: dict[str, Any], what: str, hint: str) -> None:
    B, D = mix["B"], len(mix["means"][0])
    _require_tensor(rec, what, (B, D), hint)
    if not rec["inputs_unchanged"]:
        fail(f"{what} changed its inputs (obs or the schedule) in place", expected="inputs unchanged",
             got="modified", hint="build new tensors")
    if not rec["calls"]:
        fail(f"{what} never called eps_model", expected="one eps_model(obs, x, t) call per step", got="no call",
             hint=hint)
    if not rec["same_t"]:
        fail(f"{what}: within a step all rows must be at the same timestep", expected="t_batch = torch.full((B,), t)",
             got="different timesteps in one call", hint=hint)
    if not rec["integer_t"]:
        fail(f"{what}: the timesteps passed to eps_model must be integers", expected="an int64 tensor (B,)",
             got="floating-point timesteps", hint="t_batch = torch.full((B,), t, dtype=torch.long)")


def _judge_generator(data: dict[str, Any], values: list[float] | None, what: str, draw: str) -> None:
    if data["repeat_values"] != values:
        fail(f"{what} draws from torch's global random generator: the same generator seed gave other samples",
             expected=values[:4] if values else None, got=(data["repeat_values"] or [])[:4],
             hint=f"draw all noise from the generator you are given: {draw}")
    if data["other_values"] == values:
        fail(f"{what}: generators with different seeds gave exactly the same samples: the generator is not used",
             expected="other samples for another seed", got="identical samples", hint=f"pass the generator on: {draw}")


def judge_ddpm_sample(data: dict[str, Any], expected: dict[str, Any] | None, hidden: bool = False) -> None:
    """T calls at t = T-1, ..., 0 in that order; the mixture recovered; reproducible from the generator."""
    require_expected(expected, "judge_ddpm_sample")
    mix, main = data["mixture"], data["main"]
    T = mix["T"]
    draw = ("x = torch.randn((B, act_dim), generator=generator), then for t = T-1, ..., 1 a fresh "
            "torch.randn((B, act_dim), generator=generator) for the step's noise")
    hint = ("start from x = torch.randn((B, act_dim), generator=generator); for t in reversed(range(T)): "
            "x = ddpm_step(eps_model, obs, x, t, betas, alphas_cumprod, noise) with alphas_cumprod = "
            "torch.cumprod(1 - betas, 0) and fresh noise for t > 0")
    what = f"ddpm_sample with the exact noise predictor of a {len(mix['weights'])}-component mixture (T={T})"
    _judge_sampler_basics(main, mix, what, hint)
    calls = main["calls"]
    want = [float(t) for t in range(T - 1, -1, -1)]
    if calls != want:
        if calls == want[::-1]:
            fail(f"{what}: the timesteps run forwards, 0, 1, ..., T-1", expected="t = T-1, T-2, ..., 0",
                 got=f"t = {calls[:3]} ... {calls[-1]:g}",
                 hint="denoising goes from pure noise (t = T-1) down to t = 0: for t in reversed(range(T))")
        if len(calls) != T:
            fail(f"{what}: {len(calls)} denoising steps for T={T}", expected=f"{T} steps, t = T-1, ..., 0",
                 got=f"t = {calls[:3]} ... {calls[-3:]}", hint="one step per timestep: for t in reversed(range(T))")
        fail(f"{what}: the steps visit the wrong timesteps", expected=f"t = {want[:3]} ... {want[-2:]}",
             got=f"t = {calls[:3]} ... {calls[-2:]}", hint=hint)
    ref = expected["main"]
    _judge_recovery(main, mix, what, ref, True,
                    hint + "; check that alphas_cumprod is the cumulative product (not 1 - betas) and that "
                           "t = 0 adds no noise")
    _judge_generator(data, main["values"], what, draw)
    if not allclose(main["values"], ref["values"], rtol=1e-3, atol=1e-4):
        fail(f"{what} recovers the mixture, but not with the draws of the reference from the same generator",
             expected=ref["values"][:4], got=main["values"][:4], hint="draw in this order: " + draw)


def judge_ddim_sample(data: dict[str, Any], expected: dict[str, Any] | None, hidden: bool = False) -> None:
    """n_steps calls at the strided timesteps, descending from T-1 to 0; with all T steps the mixture is
    recovered; deterministic given x_T (eta = 0), so the strided result equals the reference's."""
    require_expected(expected, "judge_ddim_sample")
    mix = data["mixture"]
    T, n = mix["T"], mix["ddim_steps"]
    draw = "x = torch.randn((B, act_dim), generator=generator), and no other random draw (eta = 0)"
    hint = ("timesteps = torch.linspace(T - 1, 0, n_steps).round().long(); from x = randn: for each t with the "
            "next one t' (alpha_bar = 1 after the last): x0_hat = (x - sqrt(1 - ab_t) eps) / sqrt(ab_t), "
            "x = sqrt(ab_t') x0_hat + sqrt(1 - ab_t') eps")
    for key, steps in (("full", T), ("strided", n)):
        rec = data[key]
        what = f"ddim_sample with n_steps={steps} (T={T}) and the exact noise predictor"
        _judge_sampler_basics(rec, mix, what, hint)
        calls = rec["calls"]
        want = [float(round(v)) for v in np.linspace(T - 1, 0, steps)]
        if len(calls) != steps:
            fail(f"{what}: {len(calls)} network calls", expected=f"n_steps = {steps} calls", got=f"{len(calls)}",
                 hint=hint)
        if calls[0] > calls[-1] and calls != want:
            if calls[0] != T - 1:
                fail(f"{what}: the first step must be at t = T-1 = {T - 1}, where x is pure noise",
                     expected=f"t = {want[:3]} ...", got=f"t = {calls[:3]} ...", hint=hint)
            if calls[-1] != 0:
                fail(f"{what}: the last step must be at t = 0, or the result keeps the noise of t = {calls[-1]:g}",
                     expected=f"... t = {want[-2:]}", got=f"... t = {calls[-2:]}", hint=hint)
        if calls != want:
            if calls == want[::-1]:
                fail(f"{what}: the timesteps run forwards", expected=f"t = {want[:3]} ... (descending)",
                     got=f"t = {calls[:3]} ...", hint="denoise from t = T-1 down to t = 0")
            fail(f"{what}: the steps visit the wrong timesteps", expected=f"t = {want}", got=f"t = {calls}", hint=hint)
    ref = expected["strided"]
    if data["strided"]["generator_used"] and not data["strided"]["one_draw_only"] and not allclose(data["strided"]["values"], ref["values"], rtol=1e-3, atol=1e-4):
        fail(f"ddim_sample with n_steps={n}: the generator was used for more than the starting noise; DDIM with "
             "eta = 0 is deterministic given x_T (no fresh noise in the steps)",
             expected="one draw, x = torch.randn((B, act_dim), generator=generator)", got="more random draws", hint=hint)
    what = f"ddim_sample with n_steps={T} = T and the exact noise predictor"
    _judge_recovery(data["full"], mix, what, expected["full"], True,
                    hint + "; alpha_bar_t' is that of the NEXT timestep in the subset (1 after the last)")
    what = f"ddim_sample with n_steps={n} (T={T}) and the exact noise predictor"
    _judge_recovery(data["strided"], mix, what, expected["strided"], False,
                    "on a strided subset alpha_bar_t' must be that of the next timestep in the subset, not "
                    "alphas_cumprod[t - 1]; " + hint)
    _judge_generator(data, data["strided"]["values"], what, draw)
    ref = expected["strided"]
    if not allclose(data["strided"]["first_x"], ref["first_x"], rtol=1e-5, atol=1e-6):
        fail(f"{what}: the starting noise x_T is not the reference's for the same generator",
             expected=ref["first_x"][:4], got=(data["strided"]["first_x"] or [])[:4], hint=draw)
    if not allclose(data["strided"]["values"], ref["values"], rtol=1e-3, atol=1e-4):
        fail(f"{what}: from the same x_T the samples differ from the reference's; DDIM with eta = 0 is "
             "deterministic given x_T (no fresh noise in the steps)",
             expected=ref["values"][:4], got=data["strided"]["values"][:4], hint=hint)
    _judge_ddim_wide(data["wide"], expected["wide"], hint)


def _judge_ddim_wide(rec: dict[str, Any], ref: dict[str, Any], hint: str) -> None:
    """All T steps on a mixture with modes beyond +-1: recovered, and nothing clipped to [-1, 1]."""
    mix = rec["mixture"]
    T = mix["T"]
    what = (f"ddim_sample with n_steps={T} = T and the exact noise predictor of a mixture with modes at "
            f"{mix['means']} (beyond +-1, as standardised actions are)")
    _judge_sampler_basics(rec, mix, what, hint)
    got, want = np.abs(np.asarray(rec.get("values") or [], dtype=np.float64)), np.abs(np.asarray(ref["values"]))
    if got.size and want.size and got.max() <= 1.0 + 1e-6 < want.max():
        fail(f"{what}: every sample lies in [-1, 1], while the reference's go to +-{want.max():.2f}: x0_hat (or "
             "the result) is clipped to [-1, 1]", expected=f"samples near the modes {mix['means']}, e.g. {ref['values'][:4]}",
             got=f"values up to +-{got.max():.2f}, e.g. {rec['values'][:4]}",
             hint="do not clamp x0_hat (an image-diffusion habit): the kit's actions are standardised, not in "
                  "[-1, 1]; x0_hat = (x - sqrt(1 - ab_t) eps) / sqrt(ab_t) as it is")
    _judge_recovery(rec, mix, what, ref, True, hint)
    if not allclose(rec["values"], ref["values"], rtol=1e-3, atol=1e-4):
        fail(f"{what}: from the same x_T the samples differ from the reference's", expected=ref["values"][:4],
             got=rec["values"][:4], hint=hint)


# ====================================================================== ddim_sample with eta > 0

# case -> (eta of the strided run and of the step coefficients, generator seed of the coefficients' run)
_ETA_CASES: dict[str, dict[str, Any]] = {
    "visible": {"eta": 0.5, "B": 256, "seed": 31},
    "hidden": {"eta": 0.8, "B": 192, "seed": 32},
}
ETA_SIGNATURE = "ddim_sample(eps_model, obs, act_dim, alphas_cumprod, n_steps, generator=None, eta=0.0)"
ETA_DRAW = ("x = torch.randn((B, act_dim), generator=generator) first; when eta > 0, after every step but the last "
            "z = torch.randn((B, act_dim), generator=generator); with eta = 0 no draw but the first")
ETA_FORMULA = ("sigma_t = eta * sqrt((1 - ab_t') / (1 - ab_t)) * sqrt(1 - ab_t / ab_t'), "
               "x = sqrt(ab_t') x0_hat + sqrt(1 - ab_t' - sigma_t^2) eps + sigma_t z")
COEF_RTOL, COEF_ATOL = 1e-3, 1e-4
"""the step coefficients against the reference's (float32 sampling, exact least squares: the reference's own
residual is about 1e-7)"""
RESIDUAL_MAX = 1e-3
RESIDUAL_FLOOR = 1e-5
"""a step's relative least-squares residual is recorded as at least this: a correct step's (about 1e-7) is float32
rounding, whose digits change with the CPU and the thread count, so the expected data keep none of them"""
"""a step whose new x is not sqrt-linear in (x, eps, z) up to this relative residual is not a DDIM step"""


def _n_draws(gen: torch.Generator, seed: int, shape: tuple[int, int], most: int) -> int | None:
    """How many ``torch.randn(shape, generator=...)`` draws took a generator seeded with ``seed`` to the state
    of ``gen`` (0 .. ``most``), or None when no such count does (other shapes or other kinds of draws)."""
    g = torch.Generator().manual_seed(seed)
    state = gen.get_state()
    for k in range(most + 1):
        if torch.equal(g.get_state(), state):
            return k
        torch.randn(shape, generator=g)
    return None


def _takes_eta(fn: Callable[..., Any]) -> tuple[bool, list[str]]:
    """Whether ``fn`` accepts the keyword ``eta`` (a parameter of that name, or ``**kwargs``), and its parameters."""
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return True, []  # no signature to read: the call shows it
    names = [str(p) for p in params.values()]
    takes = "eta" in params or any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
    return takes, names


class _NoiseEps:
    """A noise 'predictor' that answers every call with fresh seeded noise, independent of x_t, and records
    (x_t, eps): the new x of a DDIM step is then ``a x + b eps + c z`` with (a, b, c) read off by least squares
    over all rows (x, eps and the step's noise z are independent), whatever order the sampler computes in."""

    def __init__(self, seed: int):
        self.g = torch.Generator().manual_seed(seed)
        self.x: list[torch.Tensor] = []
        self.eps: list[torch.Tensor] = []
        self.t: list[float] = []

    def __call__(self, obs: torch.Tensor, x_t: torch.Tensor, t: Any) -> torch.Tensor:
        eps = torch.randn(x_t.shape, generator=self.g)
        self.x.append(x_t.detach().double().clone())
        self.eps.append(eps.double())
        flat = torch.as_tensor(t).reshape(-1)
        self.t.append(float(flat[0]) if flat.numel() else float("nan"))
        return eps.to(x_t.dtype)


def _step_coefficients(fn: Callable[..., Any], mix: dict[str, Any], case: dict[str, Any], eta: float) -> dict[str, Any]:
    """Runs ``ddim_sample(..., eta=eta)`` with ``_NoiseEps`` on the probes' schedule and reads off, for every step
    i, the coefficients of ``x_{i+1}`` on ``x_i``, ``eps_i`` and the i-th step noise of the generator (the draws
    after the starting noise; the last step gets one more draw, which a correct sampler never makes)."""
    T, n, B, D = mix["T"], mix["ddim_steps"], case["B"], len(mix["means"][0])
    _, ac = _logsnr_schedule(T)
    model = _NoiseEps(case["seed"] + 1000)
    obs = torch.zeros(B, mix["O"])
    gen = torch.Generator().manual_seed(case["seed"])
    with isolated_rng(12):
        out, err = _call(fn, model, obs, D, f32(ac), n, gen, eta=eta)
    rec: dict[str, Any] = {"eta": eta, "n_steps": n, "T": T, "ac": plain(ac), "calls": model.t,
                           "n_draws": _n_draws(gen, case["seed"], (B, D), n + 2)}
    if err is not None or not isinstance(out, torch.Tensor) or tuple(out.shape) != (B, D) or len(model.x) != n:
        rec.update(coefficients=None, error=err or f"{type_name(out)} after {len(model.x)} calls")
        return rec
    draws = torch.Generator().manual_seed(case["seed"])
    torch.randn((B, D), generator=draws)  # the starting noise
    zs = [torch.randn((B, D), generator=draws).double() for _ in range(n)]
    coefs, resid = [], []
    for i in range(n):
        nxt = model.x[i + 1] if i + 1 < n else out.detach().double()
        A = torch.stack([model.x[i].reshape(-1), model.eps[i].reshape(-1), zs[i].reshape(-1)], dim=1)  # (B D, 3)
        y = nxt.reshape(-1, 1)
        sol = torch.linalg.lstsq(A, y).solution
        coefs.append([float(v) for v in sol[:, 0]])
        scale = float(y.pow(2).mean().sqrt()) or 1.0
        r = float((A @ sol - y).pow(2).mean().sqrt()) / scale if torch.all(torch.isfinite(y)) else 1e30
        resid.append(max(r, RESIDUAL_FLOOR))  # below it float32 rounding, which differs from CPU to CPU
    rec.update(coefficients=coefs, residuals=resid)
    return rec


def probe_ddim_eta(ddim_sample: Callable[..., Any], hidden: bool = False) -> dict[str, Any]:
    """``ddim_sample`` with eta > 0: on the exact predictor of the DDIM check (its strided steps, at the case's
    eta; again under another global seed and with another generator seed; at eta = 1 with all T steps, which is
    DDPM), and each step's coefficients on (x, eps, z) read off with a noise predictor, at eta and at eta = 0."""
    takes, params = _takes_eta(ddim_sample)
    if not takes:  # every key the probe writes, so the grader sees this probe's data; the judge says what is wrong
        return {"takes_eta": False, "params": params, **dict.fromkeys(
            ("mixture", "eta", "strided", "full", "eta0_values", "repeat_values", "other_values", "steps",
             "steps_eta0"))}
    mix = _MIXTURES["hidden" if hidden else "visible"]
    case = _ETA_CASES["hidden" if hidden else "visible"]
    seed_a, seed_b = mix["gen_seeds"]
    T, n, eta = mix["T"], mix["ddim_steps"], case["eta"]
    strided = _run_sampler(ddim_sample, mix, seed_a, 10, "ddim", n, eta=eta)
    repeat = _run_sampler(ddim_sample, mix, seed_a, 11, "ddim", n, eta=eta)
    other = _run_sampler(ddim_sample, mix, seed_b, 10, "ddim", n, eta=eta)
    deterministic = _run_sampler(ddim_sample, mix, seed_a, 10, "ddim", n, eta=0.0)
    full = _run_sampler(ddim_sample, mix, seed_a, 10, "ddim", T, eta=1.0)
    return {"takes_eta": True, "params": params, "mixture": {k: v for k, v in mix.items() if k != "gen_seeds"},
            "eta": eta, "strided": strided, "full": full, "eta0_values": deterministic.get("values"),
            "repeat_values": repeat.get("values"), "other_values": other.get("values"),
            "steps": _step_coefficients(ddim_sample, mix, case, eta),
            "steps_eta0": _step_coefficients(ddim_sample, mix, case, 0.0)}


def judge_ddim_eta(data: dict[str, Any], expected: dict[str, Any] | None, hidden: bool = False) -> None:
    """Song et al.'s eq. 12 on the strided timesteps: the draws of the contract, each step's coefficients on
    (x, eps, z) those of the reference, the reference's samples for the same generator, and with eta = 1 on all T
    steps the mixture recovered with DDPM's spread."""
    if not data.get("takes_eta", True):
        fail("ddim_sample takes no argument eta", expected=ETA_SIGNATURE,
             got=f"ddim_sample({', '.join(data.get('params') or [])})",
             hint="add eta=0.0 to the signature (with eta = 0 it is the deterministic DDIM you have); for eta > 0 "
                  + ETA_FORMULA)
    require_expected(expected, "judge_ddim_eta")
    mix, eta, rec = data["mixture"], data["eta"], data["strided"]
    T, n = mix["T"], mix["ddim_steps"]
    what = f"ddim_sample with eta={eta}, n_steps={n} (T={T}) and the exact noise predictor"
    hint = f"at each step: x0_hat = (x - sqrt(1 - ab_t) eps) / sqrt(ab_t), {ETA_FORMULA}"
    _judge_sampler_basics(rec, mix, what, hint + "; 1 - ab_t' - sigma_t^2 must not go below 0")
    want = [float(round(v)) for v in np.linspace(T - 1, 0, n)]
    if rec["calls"] != want:
        fail(f"{what}: the steps visit the wrong timesteps", expected=f"t = {want}", got=f"t = {rec['calls']}",
             hint="the timesteps do not depend on eta: torch.linspace(T - 1, 0, n_steps).round().long()")
    steps, steps0 = data["steps"], data["steps_eta0"]
    if 0 in (steps0["n_draws"], steps["n_draws"]):
        fail("ddim_sample did not draw its starting noise from the generator you are given",
             expected="x = torch.randn((B, act_dim), generator=generator)", got="no draw from the generator",
             hint=ETA_DRAW)
    if steps0["n_draws"] != 1:
        fail(f"ddim_sample with eta=0 drew {steps0['n_draws'] if steps0['n_draws'] is not None else 'other'} "
             "times from the generator: with eta = 0 draw the starting noise only",
             expected="1 draw, x = torch.randn((B, act_dim), generator=generator)",
             got=f"{steps0['n_draws']} draws of shape (B, act_dim)" if steps0["n_draws"] is not None else "other draws",
             hint="draw the step noise z only when eta > 0 (its sigma_t is 0 at eta = 0, but the draw still moves the "
                  "generator on, and the contract fixes the draws): " + ETA_DRAW)
    draws = steps["n_draws"]
    if draws == 1:
        if allclose(rec["values"], data["eta0_values"], rtol=1e-6, atol=1e-7):
            fail(f"{what}: the samples are those of eta = 0: eta is ignored",
                 expected=f"noise sigma_t z added after every step but the last ({n - 1} draws after the starting noise)",
                 got="the deterministic DDIM's samples, no draw after the starting noise", hint=ETA_FORMULA)
        fail(f"{what}: the step noise z is not from the generator you are given (torch's global random generator, "
             "or a new generator?)", expected=f"{n} draws from the generator: the starting noise, then {n - 1} steps'",
             got="the starting noise only", hint="draw every z from the generator: " + ETA_DRAW)
    if draws == n + 1:
        fail(f"{what}: noise is drawn at the last step too ({n + 1} draws from the generator)",
             expected=f"{n} draws: the starting noise, then one after each of the first {n - 1} steps",
             got=f"{n + 1} draws", hint="the last step (ab_t' = 1) has sigma = 0: draw nothing there; " + ETA_DRAW)
    if draws != n:
        fail(f"{what}: the generator was not used as the contract says", expected=f"{n} draws of shape (B, act_dim)",
             got=f"{draws} draws" if draws is not None else "draws of another shape or kind", hint=ETA_DRAW)
    ref, ref0 = expected["steps"]["coefficients"], expected["steps_eta0"]["coefficients"]
    coefs = steps["coefficients"]
    if coefs is None:
        fail(f"ddim_sample with eta={eta} and a noise predictor did not run {n} steps", expected=f"{n} calls, (B, D) out",
             got=steps.get("error"), hint=hint)
    ts = [int(t) for t in want]
    for i, ((a, b, c), (ra, rb, rc), (_, rb0, _)) in enumerate(zip(coefs, ref, ref0)):
        at = f"{what}: the step from t = {ts[i]}" + (f" to t' = {ts[i + 1]}" if i + 1 < n else " (the last)")
        if steps["residuals"][i] > RESIDUAL_MAX:
            fail(f"{at} is not of the form a x + b eps + sigma z", expected="x_t' = sqrt(ab_t') x0_hat + "
                 "sqrt(1 - ab_t' - sigma_t^2) eps + sigma_t z", got=f"relative residual {steps['residuals'][i]:.2g}",
                 hint="no clipping, no other terms; " + hint)
        if not close(c, rc, COEF_RTOL, COEF_ATOL):
            hint_c = ETA_FORMULA
            if close(c, rc ** 2 / eta, 1e-2, COEF_ATOL):
                hint_c = ("your sigma_t is eta * (1 - ab_t') / (1 - ab_t) * (1 - ab_t / ab_t'): the ratios are not "
                          "under square roots; sigma_t = eta * sqrt((1 - ab_t') / (1 - ab_t)) * sqrt(1 - ab_t / ab_t')")
            fail(f"{at}: the step noise z is scaled by {c:.5g}" + (" (sigma without the square root)"
                 if hint_c != ETA_FORMULA else ""), expected=f"sigma_t = {rc:.5g}", got=f"{c:.5g}", hint=hint_c)
        if not close(b, rb, COEF_RTOL, COEF_ATOL):
            if close(b, rb0, COEF_RTOL, COEF_ATOL) and rc > 1e-3:
                fail(f"{at}: eps keeps its coefficient of eta = 0, sqrt(1 - ab_t'); with noise it is "
                     "sqrt(1 - ab_t' - sigma_t^2)", expected=f"x's coefficient on eps {rb:.5g}", got=f"{b:.5g}",
                     hint="the noise sigma_t z takes its share of the variance 1 - ab_t' from the eps term: "
                          + ETA_FORMULA)
            fail(f"{at}: wrong coefficient on eps", expected=f"{rb:.5g}", got=f"{b:.5g}", hint=hint)
        if not close(a, ra, COEF_RTOL, COEF_ATOL):
            fail(f"{at}: wrong coefficient on x (through x0_hat)", expected=f"{ra:.5g}", got=f"{a:.5g}", hint=hint)
    exp = expected["strided"]
    _judge_recovery(rec, mix, what, exp, False, hint)
    _judge_generator(data, rec["values"], what, ETA_DRAW)
    if not allclose(rec["values"], exp["values"], rtol=1e-3, atol=1e-4):
        fail(f"{what}: the samples differ from the reference's for the same generator", expected=exp["values"][:4],
             got=rec["values"][:4], hint="draw in this order: " + ETA_DRAW)
    full, exp = data["full"], expected["full"]
    what = f"ddim_sample with eta=1 and n_steps={T} = T (DDPM's posterior noise on every step)"
    _judge_sampler_basics(full, mix, what, hint)
    _judge_recovery(full, mix, what, exp, True, "with eta = 1 and all T steps DDIM is DDPM: " + hint)
    if not allclose(full["values"], exp["values"], rtol=1e-3, atol=1e-4):
        fail(f"{what}: the samples differ from the reference's for the same generator", expected=exp["values"][:4],
             got=full["values"][:4], hint="draw in this order: " + ETA_DRAW)


# ====================================================================== integration

ENV_ID = "course_il/ObstacleAvoid-v0"
INTEGRATION = recipe_budget(Recipe(name="check_04", n_demos=60, n_steps=3000, batch_size=256, lr=3e-3, hidden=256, depth=3,
                                   n_eval=20, train_seeds=(0,)),  # n_steps: Adam steps of the kit's train_loop
                            mix="many",         # left and right demonstrators, half each
                            T=20,               # diffusion steps of the student's cosine schedule
                            sampler="ddpm",
                            eval_seed=900_000)
SUCCESS_MIN = 0.4          # the reference: 80 % (seed 0); MSE behavior cloning gets 0 % on this data
SIDE_SHARE = (0.2, 0.8)    # share of forks passed on the left: both ways round


def warm() -> None:
    """The integration probe's demonstrations, the expected data and the stand-ins (``core.warm_checks``)."""
    warm_checks(NOTEBOOK, (ENV_ID, INTEGRATION["mix"], INTEGRATION["n_demos"], INTEGRATION["seed"]))


def probe_diffusion_integration(cosine_beta_schedule: Callable[..., Any], diffusion_loss: Callable[..., Any],
                                ddpm_sample: Callable[..., Any], hidden: bool = False) -> dict[str, Any]:
    """Trains the kit's ``DiffusionPolicy`` with the student's schedule, loss and DDPM sampler on
    many-demonstrator ObstacleAvoid (fixed seeded budget) and evaluates it on seeded episodes
    (``core.integration_probe``; the evaluation seed is not salted), with the share of forks passed on the left."""
    from course_il.policies import TorchAgent
    from course_il.policies.diffusion import DiffusionPolicy, EpsNet, diffusion_bc_loss
    from course_il.train import train_loop

    cfg = INTEGRATION

    def make_policy(demos: Any) -> DiffusionPolicy:
        obs_dim, act_dim = demos.obs.shape[1], demos.act.shape[1]
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(cfg["seed"])
            net = EpsNet(obs_dim, act_dim, hidden=cfg["hidden"], depth=cfg["depth"])
        betas = cosine_beta_schedule(cfg["T"])
        return DiffusionPolicy(net, betas, loss_fn=diffusion_loss, ddpm_sample=ddpm_sample, seed=cfg["seed"],
                               sampler=cfg["sampler"]).normalize_to(demos.tensors()[1])

    def left_share(result: Any) -> dict[str, Any]:
        sides = "".join(str((tr.final_info or {}).get("fork_sides", "")) for tr in result.trajectories or [])
        return {"left_share": sides.count("L") / len(sides) if sides else None}

    return integration_probe(ENV_ID, cfg, make_policy, diffusion_bc_loss, train_loop,
                             lambda policy: TorchAgent(policy, seed=cfg["seed"]), salted=False, window=100,
                             after_eval=left_share)


def judge_diffusion_integration(data: dict[str, Any], expected: dict[str, Any] | None = None,
                                hidden: bool = False) -> None:
    loss = data["final_loss"]
    if loss is None or not np.isfinite(loss):
        fail("training the diffusion policy with your functions gave a NaN or infinite loss",
             expected="a finite loss", got=loss, hint="the unit checks above should pass first")
    judge_success(data, SUCCESS_MIN, "the diffusion policy",
                  hint="the reference solution passes with this budget; the unit checks above should pass first")
    share = data["left_share"]
    if share is None or not SIDE_SHARE[0] <= share <= SIDE_SHARE[1]:
        fail("the diffusion policy does not use both ways round the obstacles",
             expected=f"a share of left passes in [{SIDE_SHARE[0]:.0%}, {SIDE_SHARE[1]:.0%}]",
             got="no forks passed" if share is None else f"{share:.0%} left",
             hint="sampling should pick one of the two modes at random; check ddpm_sample's noise")


# ====================================================================== stand-ins
# Where a check reaches the functions below and the student's fails its own check, it runs with the
# reference solution's instead (autograder.core.install_stand_ins, from solutions/: the instructor's
# grading), so one mistake costs one exercise; without solutions/ it runs the student's own and says so.

USES: dict[str, tuple[str, ...]] = {
    "diffusion_loss": ("q_sample",),
    "ddpm_sample": ("ddpm_step",),
    "diffusion_integration": ("cosine_beta_schedule", "q_sample", "diffusion_loss", "ddpm_step", "ddpm_sample"),
}
"""which earlier exercises each check may run with a stand-in for (dependencies first)"""

# ====================================================================== registry

CHECKS: dict[str, Check] = {
    "cosine_beta_schedule": Check("cosine_beta_schedule", ("cosine_beta_schedule",), probe_cosine_beta_schedule,
                                  judge_cosine_beta_schedule, points=2),
    "q_sample": Check("q_sample", ("q_sample",), probe_q_sample, judge_q_sample, points=2),
    "diffusion_loss": Check("diffusion_loss", ("diffusion_loss",), probe_diffusion_loss, judge_diffusion_loss,
                            points=3),
    "ddpm_step": Check("ddpm_step", ("ddpm_step",), probe_ddpm_step, judge_ddpm_step, points=3),
    "ddpm_sample": Check("ddpm_sample", ("ddpm_sample",), probe_ddpm_sample, judge_ddpm_sample, points=3),
    "ddim_sample": Check("ddim_sample", ("ddim_sample",), probe_ddim_sample, judge_ddim_sample, points=3),
    "ddim_eta": Check("ddim_eta", ("ddim_sample",), probe_ddim_eta, judge_ddim_eta, points=2),
    # trains a diffusion policy: 27 s at load 3 from the zygote, 47 s in a fresh interpreter at load 5 (it once
    # timed out at 60 s, a correct solution); its timeout is as long as an nbgrader test cell may run
    "diffusion_integration": Check("diffusion_integration", ("cosine_beta_schedule", "diffusion_loss", "ddpm_sample"),
                                   probe_diffusion_integration, judge_diffusion_integration,
                                   cases=("visible",), uses_expected=False, points=4, timeout=120.0, measured=47.0),
}
install_stand_ins(CHECKS, NOTEBOOK, USES)


# ====================================================================== the notebook's front ends

check_cosine_beta_schedule = front_end(CHECKS, "cosine_beta_schedule", NOTEBOOK,
    "Check a student's ``cosine_beta_schedule(T, s=0.008) -> betas (T,)``.")
check_q_sample = front_end(CHECKS, "q_sample", NOTEBOOK,
    "Check a student's ``q_sample(x0 (B, D), t (B,), noise (B, D), alphas_cumprod (T,)) -> x_t (B, D)``.")
check_diffusion_loss = front_end(CHECKS, "diffusion_loss", NOTEBOOK,
    "Check a student's ``diffusion_loss(eps_model, obs, act, alphas_cumprod, generator=None) -> ()``.")
check_ddpm_step = front_end(CHECKS, "ddpm_step", NOTEBOOK,
    "Check a student's ``ddpm_step(eps_model, obs, x_t, t, betas, alphas_cumprod, noise) -> x_{t-1}``.")
check_ddpm_sample = front_end(CHECKS, "ddpm_sample", NOTEBOOK,
    "Check ``ddpm_sample(eps_model, obs, act_dim, betas, generator=None) -> (B, D)`` with an exact predictor.")
check_ddim_sample = front_end(CHECKS, "ddim_sample", NOTEBOOK,
    "Check ``ddim_sample(eps_model, obs, act_dim, alphas_cumprod, n_steps, generator=None) -> (B, D)``.")
check_ddim_eta = front_end(CHECKS, "ddim_eta", NOTEBOOK,
    "Check ``ddim_sample(..., generator=None, eta=0.0)`` with eta > 0 (Song et al. 2021, eq. 12) with an exact predictor.")
check_diffusion_integration = front_end(CHECKS, "diffusion_integration", NOTEBOOK,
    "Train the kit's diffusion policy with the student's functions and require the success threshold.",
    SUCCESS_MIN, lambda data: f"left at {data['left_share']:.0%} of the forks")
