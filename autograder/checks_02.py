"""Checks of notebook 02 (Gaussian mixtures): ``gmm_log_prob``, ``gmm_sample`` and their integration.

Each ``check_<name>(...)`` runs a probe (calls the student's functions on inputs
chosen here and returns plain data) and a judge (raises ``AssertionError`` with
what was expected, what came back and a hint), like ``checks_01``.

The references are independent of the solution notebook:

* ``gmm_log_prob`` is compared with ``torch.distributions.MixtureSameFamily``
  (a ``Categorical`` over ``Independent(Normal)`` components), evaluated here in
  float64 on the same inputs, which the judge rebuilds from the case's seed
  (it never trusts inputs echoed by the probe). Where a value is wrong, the
  judge evaluates the typical mistakes (std used as log-std, a missing term,
  the softmax over the wrong axis, ...) on the same inputs and names the one
  that matches.
* ``gmm_sample`` is judged by seeded statistical tests on thousands of draws
  from a mixture whose components are far apart (so each draw can be traced
  to its component in every dimension) and by properties: one component per
  row, the generator's seed decides everything, torch's global RNG is left alone.

**False rejections.** A correct sampler that draws in another order than the
reference gives other samples, so its statistics are random. Each case runs
``n`` two-sided z-tests (component frequencies, per-component means and
variances), each at level ``ALPHA / n`` (Bonferroni), so a correct sampler is
rejected with probability at most ``ALPHA = 1e-4`` per case: about once in
5,000 gradings of both cases. The reference solution draws exactly the seeded
samples the tests were run on, and passes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from statistics import NormalDist
from typing import Any

import numpy as np
import torch

from autograder.core import (Check, fail, front_end, install_stand_ins, integration_probe, isolated_rng, judge_success,
                             plain, probe_seed, recipe_budget, type_name, unchanged, warm_checks)
from course_il.recipe import Recipe

NOTEBOOK = "02_gaussian_mixtures"
LOG_2PI = math.log(2 * math.pi)
ALPHA = 1e-4
"""family-wise false-rejection rate of the statistical tests of one sampler case"""

# ====================================================================== shared



def _error(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {str(exc).strip().splitlines()[0] if str(exc).strip() else ''}"


def _tensor_record(out: Any, shape: tuple[int, ...]) -> dict[str, Any]:
    """Type, shape, dtype and finiteness of a returned value (values are added by the caller)."""
    rec: dict[str, Any] = {"type": type_name(out), "want_shape": list(shape)}
    if isinstance(out, torch.Tensor):
        rec.update(shape=list(out.shape), dtype=str(out.dtype).replace("torch.", ""),
                   finite=bool(torch.isfinite(out.detach()).all()) if out.is_floating_point() else True)
    return rec


def _judge_tensor(fn: str, rec: dict[str, Any], what: str) -> None:
    if "error" in rec:
        return
    want = tuple(rec["want_shape"])
    if rec["type"] != "torch.Tensor":
        fail(f"{fn} must return a torch tensor of shape {want} ({what})", expected="torch.Tensor",
             got=rec["type"], hint="stay in torch: no .item(), .numpy() or Python lists")
    if tuple(rec["shape"]) != want:
        fail(f"{fn} returns the wrong shape ({what})", expected=f"shape {want}", got=f"shape {tuple(rec['shape'])}",
             hint=_shape_hint(fn, want, tuple(rec["shape"])))
    if not rec["dtype"].startswith("float"):
        fail(f"{fn} must return floating-point values ({what})", expected="a float tensor", got=rec["dtype"])


def _shape_hint(fn: str, want: tuple[int, ...], got: tuple[int, ...]) -> str:
    if fn == "gmm_log_prob":
        B = want[0]
        if got == ():
            return "return one log-density per row (B,), do not sum or average over the batch"
        if len(got) == 2 and got[0] == B:
            return ("you return one value per component (or per dimension): sum the per-dimension log-densities "
                    "over D, add the log-weights, then torch.logsumexp over the K components (dim=-1)")
        if len(got) == 3:
            return "sum the Gaussian log-densities over the action dimensions D before mixing over K"
        return "the result has one entry per row of the batch: shape (B,)"
    return "one action per row: pick one component per row, then one Gaussian draw of all D dimensions"


# ====================================================================== gmm_log_prob

# case -> B, K, D, seed, range of the log-stds. The main case (K=3, D=2) keeps the typical mistakes apart.
_LP_CASES: dict[str, dict[str, dict[str, Any]]] = {
    "visible": {
        "main": {"B": 6, "K": 3, "D": 2, "seed": 11, "log_std": (-1.5, 0.7)},
        "positive_log_stds": {"B": 6, "K": 3, "D": 2, "seed": 12, "log_std": (0.15, 0.9)},
        "one_component": {"B": 5, "K": 1, "D": 3, "seed": 13, "log_std": (-1.0, 0.5)},
        "one_action_dim": {"B": 7, "K": 4, "D": 1, "seed": 14, "log_std": (-1.0, 0.5)},
        "batch_of_one": {"B": 1, "K": 2, "D": 2, "seed": 15, "log_std": (-1.0, 0.5)},
    },
    "hidden": {
        "main": {"B": 5, "K": 4, "D": 3, "seed": 21, "log_std": (-1.2, 0.6)},
        "positive_log_stds": {"B": 4, "K": 2, "D": 3, "seed": 22, "log_std": (0.2, 1.0)},
        "one_component": {"B": 6, "K": 1, "D": 1, "seed": 23, "log_std": (-2.0, 1.0)},
        "one_action_dim": {"B": 3, "K": 5, "D": 1, "seed": 24, "log_std": (-1.0, 0.5)},
        "wide": {"B": 9, "K": 6, "D": 4, "seed": 25, "log_std": (-1.0, 0.3)},
    },
}
_EXTREME_SEED = {"visible": 31, "hidden": 32}
_GRAD_COEF = 0.37  # the probe backpropagates sum_b (1 + 0.37 b) * log_prob_b: no cancellation between rows


def lp_inputs(case: dict[str, Any]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """The float32 inputs of one case, from its seed (NumPy: stable across versions)."""
    B, K, D = case["B"], case["K"], case["D"]
    rng = np.random.default_rng(probe_seed(case["seed"]))
    logits = rng.normal(0.0, 1.5, (B, K))
    means = rng.normal(0.0, 1.0, (B, K, D))
    log_stds = rng.uniform(*case["log_std"], (B, K, D))
    k = rng.integers(0, K, B)
    rows = np.arange(B)
    act = means[rows, k] + np.exp(log_stds[rows, k]) * rng.normal(0.0, 1.2, (B, D))
    f = lambda x: torch.from_numpy(np.asarray(x, dtype=np.float32))  # noqa: E731
    return f(logits), f(means), f(log_stds), f(act)


def lp_extreme_inputs(seed: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Logits of +-1e3 and log-stds from -10 to 5, where exp() overflows or underflows in float32.

    Row by row: a dominant far-away component with a weak close one (log(softmax) gives -inf for the weak
    one), every component sharp and far (exp of the log-densities underflows to 0), a dominant wide
    component, logits of +1e3 twice, and moderate rows with log-stds of 5 and -10.
    """
    rng = np.random.default_rng(probe_seed(seed))
    K, D = 3, 2
    means = rng.normal(0.0, 1.0, (8, K, D))
    logits = np.array([[1e3, -1e3, 0.0], [-1e3, 1e3, -1e3], [1e3, 1e3, -1e3], [0.0, 1e3, -1e3],
                       [-1e3, -1e3, 1e3], [0.5, -0.5, 1.0], [1e3, -1e3, -1e3], [0.0, 0.0, 0.0]])
    log_stds = np.array([[-10, 0, 0], [-10, -10, -10], [5, -3, 0], [0, -10, 5],
                         [-10, 5, -10], [5, 5, 5], [-10, -10, -10], [-10, -3, 5]], dtype=np.float64)
    log_stds = np.repeat(log_stds[:, :, None], D, axis=2)
    log_stds[:, :, 1] += rng.uniform(-0.5, 0.0, (8, K))  # the dimensions differ a little
    act = means[:, 1] + rng.uniform(0.2, 0.6, (8, D)) * rng.choice([-1.0, 1.0], (8, D))  # near component 1
    act[6] = means[6, 0]  # exactly on the mean of a sharp dominant component
    f = lambda x: torch.from_numpy(np.asarray(x, dtype=np.float32))  # noqa: E731
    return f(logits), f(means), f(log_stds), f(act)


def _probe_lp_once(gmm_log_prob: Callable[..., Any], inputs: tuple[torch.Tensor, ...],
                   grads: bool = False) -> dict[str, Any]:
    logits, means, log_stds, act = (x.clone().requires_grad_(grads and i < 3) for i, x in enumerate(inputs))
    kept = unchanged(logits, means, log_stds, act)
    B = act.shape[0]
    try:
        out = gmm_log_prob(logits, means, log_stds, act)
    except NotImplementedError:
        raise  # an unfinished exercise: the grader says so in one sentence
    except Exception as exc:  # noqa: BLE001 - the student's error is the verdict
        return {"error": _error(exc), "want_shape": [B]}
    rec = _tensor_record(out, (B,))
    if isinstance(out, torch.Tensor) and out.is_floating_point():
        rec["values"] = plain(out.detach().double().reshape(-1)[:64])
        if grads:
            rec["grads"] = {}
            if out.requires_grad and tuple(out.shape) == (B,):
                coef = 1.0 + _GRAD_COEF * torch.arange(B, dtype=out.dtype)
                try:
                    (out * coef).sum().backward()
                except RuntimeError as exc:
                    rec["backward_error"] = _error(exc)
            for name, x in (("logits", logits), ("means", means), ("log_stds", log_stds)):
                rec["grads"][name] = None if x.grad is None else plain(x.grad.double())
    rec["inputs_unchanged"] = kept()
    return rec


def probe_gmm_log_prob(gmm_log_prob: Callable[..., Any], hidden: bool = False) -> dict[str, Any]:
    """Calls ``gmm_log_prob`` on the seeded cases of ``_LP_CASES`` and on extreme inputs."""
    case = "hidden" if hidden else "visible"
    data: dict[str, Any] = {}
    with isolated_rng(0):
        for name, spec in _LP_CASES[case].items():
            data[name] = _probe_lp_once(gmm_log_prob, lp_inputs(spec), grads=(name == "main"))
        data["extreme"] = _probe_lp_once(gmm_log_prob, lp_extreme_inputs(_EXTREME_SEED[case]), grads=True)
    return data


# ---------------------------------------------------------------- the reference and the typical mistakes


def reference_log_prob(logits: torch.Tensor, means: torch.Tensor, log_stds: torch.Tensor,
                       act: torch.Tensor) -> torch.Tensor:
    """``MixtureSameFamily(Categorical(logits), Independent(Normal(means, exp(log_stds)), 1)).log_prob(act)``."""
    from torch.distributions import Categorical, Independent, MixtureSameFamily, Normal

    mix = MixtureSameFamily(Categorical(logits=logits), Independent(Normal(means, log_stds.exp()), 1))
    return mix.log_prob(act)


def _components(means, log_stds, act, std=None, two_pi=True, log_std_term=True, half=True):
    std = log_stds.exp() if std is None else std
    z = (act.unsqueeze(1) - means) / std
    out = -(0.5 if half else 1.0) * z ** 2
    if log_std_term:
        out = out - torch.log(std)
    if two_pi:
        out = out - 0.5 * LOG_2PI
    return out  # (B, K, D)


def _mix(log_w, comp):
    return torch.logsumexp(log_w + comp.sum(-1), dim=-1)


# name -> (mistake, function of float64 inputs). Tried in this order when a value is wrong.
_LP_MISTAKES: tuple[tuple[str, str, Callable[..., torch.Tensor]], ...] = (
    ("std_as_log_std", "you used log_stds as the standard deviation; the std is exp(log_stds) "
     "(log N(a; mu, sigma) = -((a - mu) / sigma)^2 / 2 - log sigma - log(2 pi) / 2 with sigma = exp(log_std))",
     lambda l, m, s, a: _mix(torch.log_softmax(l, -1), _components(m, s, a, std=s))),
    ("log_std_term_missing", "the -log(sigma) term of the Gaussian log-density is missing (the normaliser "
     "1 / sigma): log N = -z^2 / 2 - log_std - log(2 pi) / 2",
     lambda l, m, s, a: _mix(torch.log_softmax(l, -1), _components(m, s, a, log_std_term=False))),
    ("two_pi_missing", "the constant -log(2 pi) / 2 per action dimension is missing from the Gaussian log-density",
     lambda l, m, s, a: _mix(torch.log_softmax(l, -1), _components(m, s, a, two_pi=False))),
    ("half_missing", "the factor 1/2 of the squared z-score is missing: log N = -z^2 / 2 - ...",
     lambda l, m, s, a: _mix(torch.log_softmax(l, -1), _components(m, s, a, half=False))),
    ("softmax_wrong_axis", "the softmax over the wrong axis: the mixture weights are normalised over the batch "
     "(dim=0) instead of over the K components (dim=-1)",
     lambda l, m, s, a: _mix(torch.log_softmax(l, 0), _components(m, s, a))),
    ("weights_ignored", "the mixture weights are ignored: every component counts as 1/K whatever the logits",
     lambda l, m, s, a: _mix(torch.full_like(l, -math.log(l.shape[-1])), _components(m, s, a))),
    ("weights_dropped", "the mixture weights are ignored: you sum the component densities without any weights",
     lambda l, m, s, a: _mix(torch.zeros_like(l), _components(m, s, a))),
    ("logits_not_normalised", "the logits are used as log-weights without normalising them; "
     "use torch.log_softmax(logits, dim=-1)",
     lambda l, m, s, a: _mix(l, _components(m, s, a))),
    ("probabilities_as_log_weights", "you add the weights softmax(logits) where their logarithm belongs; "
     "use torch.log_softmax(logits, dim=-1)",
     lambda l, m, s, a: _mix(torch.softmax(l, -1), _components(m, s, a))),
    ("max_instead_of_logsumexp", "`max` instead of `logsumexp` over the components: the mixture's density is a "
     "weighted *sum* of the component densities, log p = logsumexp_k(log w_k + log N_k), not their maximum",
     lambda l, m, s, a: (torch.log_softmax(l, -1) + _components(m, s, a).sum(-1)).max(-1).values),
    ("mixture_per_dimension", "you mixed each action dimension separately (logsumexp over K per dimension, then a "
     "sum over D); one component must explain all D dimensions of an action together: sum over D first, "
     "then logsumexp over K",
     lambda l, m, s, a: torch.logsumexp(torch.log_softmax(l, -1).unsqueeze(-1) + _components(m, s, a), dim=1).sum(-1)),
    ("mean_over_dims", "you averaged the per-dimension log-densities over D; a diagonal Gaussian's log-density "
     "is their sum",
     lambda l, m, s, a: torch.logsumexp(torch.log_softmax(l, -1) + _components(m, s, a).mean(-1), dim=-1)),
    ("log_of_softmax", "log(softmax(logits)) underflows to -inf for logits of -1e3 (exp(-2000) is 0 in float32 "
     "and float64): use torch.log_softmax(logits, dim=-1)",
     lambda l, m, s, a: _mix(torch.log(torch.softmax(l, -1)), _components(m, s, a))),
)
_LP_HINT = ("log p(a) = logsumexp_k [ log_softmax(logits)_k + sum_d log N(a_d; mu_kd, exp(log_std_kd)) ] with "
            "torch.logsumexp and torch.log_softmax (stable at any logits)")


def _lp_close(got: Any, ref: np.ndarray) -> bool:
    try:
        g = np.asarray(got, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    if g.shape != ref.shape or not np.all(np.isfinite(g)):
        return False
    return bool(np.all(np.abs(g - ref) <= 1e-4 + 1e-5 * np.abs(ref)))


def _f64(inputs: tuple[torch.Tensor, ...]) -> tuple[torch.Tensor, ...]:
    return tuple(x.double() for x in inputs)


def _diagnose_lp(values: Any, inputs: tuple[torch.Tensor, ...]) -> str | None:
    x = _f64(inputs)
    for name, text, f in _LP_MISTAKES:
        with torch.no_grad():
            try:
                cand = f(*x).numpy()
            except (RuntimeError, ValueError):
                continue
        if np.all(np.isfinite(cand)) and _lp_close(values, cand):
            return text
    return None


def _judge_lp_values(name: str, rec: dict[str, Any], inputs: tuple[torch.Tensor, ...]) -> None:
    ref = reference_log_prob(*_f64(inputs)).numpy()
    if _lp_close(rec.get("values"), ref):
        return
    B, K, D = inputs[1].shape
    values = rec.get("values")
    hint = _diagnose_lp(values, inputs) or _LP_HINT
    if values is not None and not np.all(np.isfinite(np.asarray(values, dtype=np.float64))):
        hint = ("your values are not finite (inf or nan)" + ("" if name == "extreme" else " on ordinary inputs")
                + ": " + _LP_HINT)
    fail(f"gmm_log_prob gives the wrong log-density for B={B}, K={K}, D={D} ({name} case)",
         expected=[float(v) for v in ref[:6]], got=values if values is None else [float(v) for v in values[:6]],
         hint=hint)


def judge_gmm_log_prob(data: dict[str, Any], expected: dict[str, Any] | None = None, hidden: bool = False) -> None:
    """Verdict on ``probe_gmm_log_prob`` data against ``torch.distributions.MixtureSameFamily``."""
    case = "hidden" if hidden else "visible"
    specs = _LP_CASES[case]
    inputs = {name: lp_inputs(spec) for name, spec in specs.items()}
    inputs["extreme"] = lp_extreme_inputs(_EXTREME_SEED[case])
    # 1. it runs and returns (B,) floats
    for name, rec in data.items():
        if "error" in rec:
            err = rec["error"]
            hint = "run your function on the shapes in the docstring and read the traceback"
            if "scale" in err and ("GreaterThan" in err or "constraint" in err):
                hint = ("torch.distributions refused a negative standard deviation: you passed log_stds as the std; "
                        "the std is log_stds.exp() (std used as log-std)")
            B, K, D = inputs[name][1].shape
            fail(f"gmm_log_prob raised an error for B={B}, K={K}, D={D} ({name} case)", expected="a (B,) tensor",
                 got=err, hint=hint)
        _judge_tensor("gmm_log_prob", rec, f"{name} case, B={rec['want_shape'][0]}")
    for name, rec in data.items():
        if not rec["inputs_unchanged"]:
            fail("gmm_log_prob changed its inputs in place", expected="logits, means, log_stds, act unchanged",
                 got="modified", hint="avoid in-place operations (-=, .sub_(), .exp_()) on the arguments")
    # 2. values: K=3, D=2 first (they keep the mistakes apart), then K=1, D=1, B=1
    # (std > 1 first: there "std used as log-std" gives finite values the judge can recognise)
    order = ["positive_log_stds", "main"] + [n for n in specs if n not in ("main", "positive_log_stds")]
    for name in order:
        _judge_lp_values(name, data[name], inputs[name])
    # 3. extremes: finite and right
    ext = data["extreme"]
    if not ext.get("finite", False):
        values = np.asarray(ext["values"], dtype=np.float64)
        bad = [i for i in range(len(values)) if not math.isfinite(values[i])]
        fail("gmm_log_prob is not finite at extreme inputs (logits of +-1e3, log-stds from -10 to 5): "
             "a naive log(sum(exp(...))) overflows or underflows there",
             expected="finite values", got=f"inf/nan in rows {bad}: {[values[i] for i in bad[:4]]}",
             hint="never exponentiate and take the log again: use torch.log_softmax for the weights and "
                  "torch.logsumexp over the components (the naive log-sum-exp overflows at logits of 1e3 and "
                  "gives log(0) = -inf when every density underflows)")
    _judge_lp_values("extreme", ext, inputs["extreme"])
    # 4. gradients reach logits, means and log-stds, and are the reference's
    for name in ("main", "extreme"):
        rec = data[name]
        grads = rec.get("grads") or {}
        missing = [k for k in ("logits", "means", "log_stds") if grads.get(k) is None]
        if missing:
            fail(f"no gradient reaches {', '.join(missing)} ({name} case): the log-density is cut off from the "
                 "autograd graph, so training could not change the network's outputs",
                 expected="gradients with respect to logits, means and log_stds",
                 got=f"no gradient for {', '.join(missing)}" + (f" ({rec['backward_error']})" if rec.get("backward_error") else ""),
                 hint="compute with torch operations on the inputs themselves: no .detach(), .item(), torch.tensor(...), "
                      "NumPy or math.* functions on tensors")
        x = [t.double().requires_grad_(i < 3) for i, t in enumerate(inputs[name])]
        out = reference_log_prob(*x)
        coef = 1.0 + _GRAD_COEF * torch.arange(out.shape[0], dtype=out.dtype)
        ref_grads = torch.autograd.grad((out * coef).sum(), x[:3])
        for gname, ref in zip(("logits", "means", "log_stds"), ref_grads):
            got = np.asarray(grads[gname], dtype=np.float64)
            ref = ref.numpy()
            scale = 1e-4 * max(1.0, float(np.abs(ref).max()))
            if got.shape != ref.shape or not np.all(np.isfinite(got)) or not np.all(np.abs(got - ref) <= scale + 1e-3 * np.abs(ref)):
                fail(f"the log-density has the right value but the wrong gradient with respect to {gname} ({name} case)",
                     expected=f"the gradient of MixtureSameFamily.log_prob (first row {np.round(ref.reshape(len(ref), -1)[0][:4], 5).tolist()})",
                     got="non-finite values" if not np.all(np.isfinite(got)) else f"first row {np.round(got.reshape(len(got), -1)[0][:4], 5).tolist()}",
                     hint="is part of the computation detached, clamped or replaced by a constant? "
                          "torch.clamp and .max() have zero gradient where they cut")


# ====================================================================== gmm_sample

# The main case: N identical rows of one mixture whose components are >= 10 std apart in every
# dimension, so each dimension of a draw says which component it came from.
_S_CASES: dict[str, dict[str, Any]] = {
    "visible": {
        "N": 6000, "seed": 1234, "weights": (0.5, 0.3, 0.2),
        "means": ((-10.0, 3.0), (0.0, -9.0), (10.0, 15.0)),
        "log_stds": ((-1.2, -0.4), (-0.7, -1.0), (-0.3, -0.9)),
        "one_component": {"N": 3000, "mean": (0.5, -1.0, 2.0), "log_std": (-0.5, 0.3, -1.5)},
        "rows": {"B": 12, "K": 3, "D": 2},
    },
    "hidden": {
        "N": 5000, "seed": 4321, "weights": (0.15, 0.45, 0.25, 0.15),
        "means": ((-18.0, 4.0, 0.0), (-6.0, -4.0, 12.0), (6.0, 12.0, -12.0), (18.0, -12.0, 24.0)),
        "log_stds": ((-0.9, -0.3, -0.6), (-1.3, -0.5, -0.2), (-0.4, -1.1, -0.8), (-0.6, -0.7, -1.4)),
        "one_component": {"N": 3000, "mean": (-2.0,), "log_std": (0.4,)},
        "rows": {"B": 10, "K": 4, "D": 3},
    },
}
_N_REPEAT = 40  # rows compared between repeated calls


def sample_inputs(spec: dict[str, Any]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """N identical rows of the case's mixture: logits (N, K), means (N, K, D), log_stds (N, K, D)."""
    N = spec["N"]
    logits = torch.log(torch.tensor(spec["weights"], dtype=torch.float32)) + 0.7  # unnormalised on purpose
    means = torch.tensor(spec["means"], dtype=torch.float32)
    log_stds = torch.tensor(spec["log_stds"], dtype=torch.float32)
    return logits.expand(N, -1).clone(), means.expand(N, -1, -1).clone(), log_stds.expand(N, -1, -1).clone()


def rows_inputs(spec: dict[str, Any], seed: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, list[int]]:
    """Rows that each make one component certain with logits of +1e3 / -1e3, tiny stds (exp(-6)); -> + the chosen k."""
    B, K, D = spec["B"], spec["K"], spec["D"]
    rng = np.random.default_rng(probe_seed(seed))
    chosen = [int(k) for k in rng.integers(0, K, B)]
    logits = np.full((B, K), -1e3)
    logits[np.arange(B), chosen] = 1e3
    means = rng.normal(0.0, 3.0, (B, K, D))
    log_stds = np.full((B, K, D), -6.0)
    f = lambda x: torch.from_numpy(np.asarray(x, dtype=np.float32))  # noqa: E731
    return f(logits), f(means), f(log_stds), chosen


def _call_sampler(gmm_sample, logits, means, log_stds, generator) -> tuple[Any, str | None]:
    args = [x.clone() for x in (logits, means, log_stds)]
    try:
        out = gmm_sample(*args, generator=generator)
    except NotImplementedError:
        raise
    except Exception as exc:  # noqa: BLE001
        return None, _error(exc)
    return out, None


def _sample_record(out: Any, err: str | None, shape: tuple[int, ...], limit: int | None = None) -> dict[str, Any]:
    if err is not None:
        return {"error": err, "want_shape": list(shape)}
    rec = _tensor_record(out, shape)
    if isinstance(out, torch.Tensor) and out.is_floating_point() and tuple(out.shape) == shape:
        x = out.detach().double()
        rec["values"] = plain(x if limit is None else x[:limit])
    return rec


def probe_gmm_sample(gmm_sample: Callable[..., Any], hidden: bool = False) -> dict[str, Any]:
    """Draws from ``gmm_sample`` with seeded generators: the main mixture, one component, certain rows,
    repeats with the same and another seed, and the global RNG before and after."""
    case = "hidden" if hidden else "visible"
    spec = _S_CASES[case]
    seed = spec["seed"]
    gen = lambda s: torch.Generator().manual_seed(probe_seed(s))  # noqa: E731
    data: dict[str, Any] = {}
    with isolated_rng(seed + 7):
        logits, means, log_stds = sample_inputs(spec)
        N, K, D = means.shape
        out, err = _call_sampler(gmm_sample, logits, means, log_stds, gen(seed))
        data["main"] = _sample_record(out, err, (N, D))
        # the same seed again, after the global RNG moved on: the same samples
        torch.manual_seed(probe_seed(seed + 99))
        torch.rand(5)
        out, err = _call_sampler(gmm_sample, logits, means, log_stds, gen(seed))
        data["repeat"] = _sample_record(out, err, (N, D), _N_REPEAT)
        out, err = _call_sampler(gmm_sample, logits, means, log_stds, gen(seed + 1))
        data["other_seed"] = _sample_record(out, err, (N, D), _N_REPEAT)
        # the global RNG: a known seed before the call, the next draws after it
        torch.manual_seed(probe_seed(seed + 3))
        out, err = _call_sampler(gmm_sample, logits[:50], means[:50], log_stds[:50], gen(seed + 2))
        data["global_after"] = plain(torch.rand(4, dtype=torch.float64))
        oc = spec["one_component"]
        mu = torch.tensor(oc["mean"], dtype=torch.float32)
        ls = torch.tensor(oc["log_std"], dtype=torch.float32)
        n1 = oc["N"]
        out, err = _call_sampler(gmm_sample, torch.zeros(n1, 1), mu.expand(n1, 1, -1).clone(),
                                 ls.expand(n1, 1, -1).clone(), gen(seed + 4))
        data["one_component"] = _sample_record(out, err, (n1, len(oc["mean"])))
        rl, rm, rs, _ = rows_inputs(spec["rows"], seed + 5)
        out, err = _call_sampler(gmm_sample, rl, rm, rs, gen(seed + 6))
        data["rows"] = _sample_record(out, err, tuple(rm.shape[::2]))
    return data


def _z_crit(n_tests: int) -> float:
    """Two-sided critical |z| of one test when ``n_tests`` share the family-wise level ``ALPHA``."""
    return NormalDist().inv_cdf(1.0 - ALPHA / (2 * n_tests))


def _var_z(sample_var: float, var: float, n: int) -> float:
    """z-score of a sample variance under N(., var): Wilson-Hilferty's cube root of chi2(n - 1) / (n - 1)."""
    nu = n - 1
    x = sample_var / var
    return (x ** (1.0 / 3.0) - (1.0 - 2.0 / (9.0 * nu))) / math.sqrt(2.0 / (9.0 * nu))


def _judge_sample_errors(data: dict[str, Any]) -> None:
    for name in ("main", "one_component", "rows", "repeat", "other_seed"):
        rec = data[name]
        if "error" in rec:
            err = rec["error"]
            hint = "run your function on the shapes in the docstring and read the traceback"
            if "probability tensor contains" in err or "invalid multinomial" in err:
                hint = ("the probabilities you gave torch.multinomial are not valid (inf or nan): a naive "
                        "exp(logits) / sum overflows at logits of 1e3; use torch.softmax(logits, dim=-1)")
            elif "generator" in err:
                hint = "pass the generator as a keyword: torch.multinomial(p, 1, generator=generator), torch.randn(..., generator=generator)"
            fail(f"gmm_sample raised an error ({name} case)", expected="a (B, D) tensor", got=err, hint=hint)
        _judge_tensor("gmm_sample", rec, f"{name} case")
        if name in ("main", "one_component", "rows") and not rec["finite"]:
            fail(f"gmm_sample returned inf or nan ({name} case)", expected="finite samples", got="inf/nan",
                 hint="the probabilities must come from torch.softmax(logits, dim=-1), the std from log_stds.exp()")


def judge_gmm_sample(data: dict[str, Any], expected: dict[str, Any] | None = None, hidden: bool = False) -> None:
    """Statistical tests and properties of ``probe_gmm_sample`` data (see the module docstring)."""
    case = "hidden" if hidden else "visible"
    spec = _S_CASES[case]
    _judge_sample_errors(data)
    weights = np.asarray(spec["weights"], dtype=np.float64)
    mus = np.asarray(spec["means"], dtype=np.float64)             # (K, D)
    sds = np.exp(np.asarray(spec["log_stds"], dtype=np.float32).astype(np.float64))  # (K, D)
    K, D = mus.shape
    x = np.asarray(data["main"]["values"], dtype=np.float64)       # (N, D)
    N = len(x)
    # 1. the generator decides everything
    first = x[:_N_REPEAT]
    if np.array_equal(np.asarray(data["other_seed"]["values"]), first):
        fail("generators with different seeds gave the same samples: the generator is not used",
             expected="other samples for another seed", got="identical samples",
             hint="draw every random number from `generator`: torch.multinomial(probs, 1, generator=generator) and "
                  "torch.randn(shape, generator=generator)")
    if not np.array_equal(np.asarray(data["repeat"]["values"]), first):
        fail("two calls with generators of the same seed gave different samples: some randomness comes from "
             "torch's global RNG, not from the generator (the sampler ignores the generator)",
             expected="the same samples for the same generator seed", got="different samples",
             hint="pass generator=generator to every torch.multinomial / torch.randn / torch.rand call; "
                  "torch.distributions' .sample() cannot take a generator, so do not use it here")
    g = torch.Generator().manual_seed(probe_seed(spec["seed"] + 3))
    if not np.allclose(np.asarray(data["global_after"]), torch.rand(4, generator=g, dtype=torch.float64).numpy(), rtol=0, atol=0):
        fail("gmm_sample draws from torch's global RNG (torch.manual_seed's stream moved during the call)",
             expected="the global RNG untouched", got="it was used",
             hint="every torch.randn / torch.rand / torch.multinomial needs generator=generator; "
                  "Categorical(...).sample() and torch.normal without a generator use the global RNG")
    # 2. which component each dimension of each draw came from
    comp_d = np.abs(x[:, None, :] - mus[None]).argmin(axis=1)       # (N, D) nearest mean per dimension
    dist = np.abs(x - mus[comp_d, np.arange(D)]) / sds[comp_d, np.arange(D)]
    if np.all(np.abs(np.diff(x, axis=0)) == 0):
        fail("every row got exactly the same sample: one draw for the whole batch",
             expected="an independent draw per row", got=f"{np.round(x[0], 3).tolist()} in all {N} rows",
             hint="draw the component indices with shape (B,) (torch.multinomial(probs, 1)) and the noise with shape (B, D)")
    if np.mean(dist > 12) > 0.01:
        fail("many samples are far from every component's mean (more than 12 standard deviations)",
             expected="mean_k + std_k * noise for the chosen component k",
             got=f"{np.mean(dist > 12):.0%} of the values are that far, e.g. {np.round(x[np.argmax(dist.max(1))], 3).tolist()}",
             hint="the sample is means[k] + log_stds[k].exp() * torch.randn(..., generator=generator); "
                  "check that you exponentiate the log-std (std used as log-std gives negative or huge spreads)")
    mixed = np.mean(np.any(comp_d != comp_d[:, :1], axis=1))
    if D > 1 and mixed > 0.005:
        fail("the dimensions of one sample come from different components: you chose a component per dimension",
             expected="one component per row for all D dimensions (0 % mixed rows)", got=f"{mixed:.1%} of the rows mixed",
             hint="draw one index k per row, shape (B,), and take all D dimensions of means[b, k] and log_stds[b, k]")
    comp = comp_d[:, 0]
    counts = np.bincount(comp, minlength=K)
    n_tests = K + 2 * K * D
    zc = _z_crit(n_tests)
    freq = counts / N
    if counts[np.argmax(weights)] == N:
        fail("every sample comes from the most likely component: the sampler takes the argmax instead of drawing",
             expected=f"component frequencies about {weights.round(3).tolist()}", got=freq.round(3).tolist(),
             hint="draw the component from the weights (torch.multinomial(torch.softmax(logits, -1), 1, generator=generator)); "
                  "argmax is a different policy (the mean of the likeliest component), not a sample")
    z_freq = (counts - N * weights) / np.sqrt(N * weights * (1 - weights))
    if np.any(np.abs(z_freq) > zc):
        hint = "draw the component index from torch.softmax(logits, dim=-1) with torch.multinomial"
        if np.allclose(freq, 1.0 / K, atol=0.03):
            hint = ("the components come up equally often whatever the weights: the mixture weights are ignored "
                    "(or the softmax runs over the wrong axis); use torch.softmax(logits, dim=-1)")
        fail(f"the components are drawn with the wrong frequencies ({N} draws; a correct sampler fails this test "
             f"with probability < {ALPHA:g})", expected=f"about {weights.round(3).tolist()}",
             got=freq.round(3).tolist(), hint=hint)
    for k in range(K):
        xk = x[comp == k]
        n = len(xk)
        m, v = xk.mean(axis=0), xk.var(axis=0, ddof=1)
        z_mean = (m - mus[k]) / (sds[k] / math.sqrt(n))
        z_var = np.array([_var_z(v[d], sds[k, d] ** 2, n) for d in range(D)])
        if np.any(np.abs(z_mean) > zc):
            fail(f"the draws of component {k} are centred in the wrong place ({n} draws; false-rejection "
                 f"rate < {ALPHA:g})", expected=f"mean {mus[k].round(3).tolist()}", got=f"mean {m.round(3).tolist()}",
                 hint="sample = means[b, k] + std * noise with noise ~ N(0, 1) (torch.randn, not torch.rand)")
        if np.any(np.abs(z_var) > zc):
            got_sd = np.sqrt(v)
            hint = "the std of component k is exp(log_stds[b, k]); the noise is standard normal (torch.randn)"
            if np.all(got_sd < 1e-6):
                hint = "there is no noise at all: you return the component's mean; add std * torch.randn(...)"
            elif np.allclose(got_sd, np.abs(np.log(sds[k])), rtol=0.1):
                hint = "std used as log-std: the spread equals |log_std|; the standard deviation is log_stds.exp()"
            elif np.allclose(got_sd, sds[k] ** 2, rtol=0.1):
                hint = "the spread is exp(log_std)^2, the variance; multiply the noise by the std exp(log_std)"
            elif np.allclose(got_sd, np.sqrt(1.0 / 12.0) * sds[k], rtol=0.1):
                hint = "uniform noise (torch.rand) instead of Gaussian noise (torch.randn)"
            fail(f"the draws of component {k} have the wrong spread ({n} draws; false-rejection rate < {ALPHA:g})",
                 expected=f"std {sds[k].round(4).tolist()}", got=f"std {got_sd.round(4).tolist()}", hint=hint)
    # 4. certain rows (logits +-1e3): each row's draw comes from that row's component
    rl, rm, rs, chosen = rows_inputs(spec["rows"], spec["seed"] + 5)
    r = np.asarray(data["rows"]["values"], dtype=np.float64)
    want = rm.double().numpy()[np.arange(len(chosen)), chosen]      # (B, D)
    off = np.abs(r - want).max(axis=1) > 0.05                        # 20 std of exp(-6)
    if off.any():
        b = int(np.argmax(off))
        hint = "choose the component of each row from that row's own weights, then take that row's mean and std"
        likeliest = np.argmax(np.asarray(rl), axis=1)
        if np.array_equal(likeliest, chosen):
            hint = ("logits of +1e3 / -1e3 make one component certain; torch.softmax(logits, dim=-1) handles "
                    "them, and gather the mean of row b's component k_b (means[arange(B), k])")
        fail(f"rows whose logits make one component certain (+1e3 against -1e3) got draws from another component "
             f"(row {b} of {len(chosen)})", expected=f"about {np.round(want[b], 3).tolist()} (component {chosen[b]})",
             got=np.round(r[b], 3).tolist(), hint=hint)
    # 5. K = 1: a plain diagonal Gaussian
    oc = spec["one_component"]
    y = np.asarray(data["one_component"]["values"], dtype=np.float64)
    mu1 = np.asarray(oc["mean"], dtype=np.float64)
    sd1 = np.exp(np.asarray(oc["log_std"], dtype=np.float32).astype(np.float64))
    n1, d1 = y.shape
    zc1 = _z_crit(2 * d1)
    zm = (y.mean(0) - mu1) / (sd1 / math.sqrt(n1))
    zv = np.array([_var_z(y[:, d].var(ddof=1), sd1[d] ** 2, n1) for d in range(d1)])
    if np.any(np.abs(zm) > zc1) or np.any(np.abs(zv) > zc1):
        fail(f"with one component (K=1) the samples should be N(mean, exp(log_std)^2) ({n1} draws; "
             f"false-rejection rate < {ALPHA:g})",
             expected=f"mean {mu1.round(3).tolist()}, std {sd1.round(3).tolist()}",
             got=f"mean {y.mean(0).round(3).tolist()}, std {y.std(0, ddof=1).round(3).tolist()}",
             hint="with K=1 the only component is chosen every time; check the shapes when K=1 or D=1 "
                  "(no .squeeze() that drops them)")


# ====================================================================== integration

ENV_ID = "course_il/ObstacleAvoid-v0"
INTEGRATION = recipe_budget(Recipe(name="check_02", n_demos=40, n_steps=2000, batch_size=256, lr=2e-3, hidden=128, depth=2,
                                   n_eval=20, train_seeds=(0,)),
                            mix="many",          # left and right demonstrators, half each
                            n_components=5,
                            temperature=0.25,    # sampling temperature of the agent (see notebook 02)
                            eval_seed=900_000)
SUCCESS_MIN = 0.7
"""Calibration with the reference solution: this budget with training seeds 0, 1, 2 reaches 95 %, 90 % and
80 % success on the 20 evaluation episodes (the check trains with seed 0), in 17-31 s of training and
23-37 s in all on a loaded 2-core machine (one thread). The check is there to catch functions that pass
the unit checks yet do not train or act together; a mixture that lands on the unimodal answer scores
near 0 % (3 % for training seed 3 of the full recipe), so a student's correct code could, rarely, too:
its minibatches and initialisation are the check's, but its float rounding is its own."""


def warm() -> None:
    """The integration probe's demonstrations, the expected data and the stand-ins (``core.warm_checks``)."""
    warm_checks(NOTEBOOK, (ENV_ID, INTEGRATION["mix"], INTEGRATION["n_demos"], INTEGRATION["seed"]))


def probe_gmm_integration(gmm_log_prob: Callable[..., Any], gmm_sample: Callable[..., Any],
                          hidden: bool = False) -> dict[str, Any]:
    """Trains a ``GMMPolicy`` with the student's two functions (the kit's ``train_loop``) on many-demonstrator
    ObstacleAvoid demos, then evaluates it on seeded episodes, acting by the student's sampler
    (``core.integration_probe``; the evaluation seed is not salted)."""
    from course_il.policies import TorchAgent
    from course_il.policies.gmm import gmm_policy_for_env
    from course_il.train import train_loop

    cfg = INTEGRATION
    # PyTorch's default initialisation and a low sampling temperature: at this small budget that measured
    # better than means started on demonstrated actions at T=1 (50 %, 5 %, 50 % on training seeds 0-2)

    def nll(policy, obs, act):
        return -policy.log_prob(obs, act).mean()

    return integration_probe(
        ENV_ID, cfg, lambda demos: gmm_policy_for_env(ENV_ID, cfg["n_components"], cfg["hidden"], cfg["depth"],
                                                      log_prob_fn=gmm_log_prob, sample_fn=gmm_sample, seed=cfg["seed"]),
        nll, train_loop, lambda policy: TorchAgent(policy, seed=cfg["seed"], mode="sample", temperature=cfg["temperature"]),
        salted=False)


def judge_gmm_integration(data: dict[str, Any], expected: dict[str, Any] | None = None, hidden: bool = False) -> None:
    """The GMM policy trained with the student's functions gets round the course often enough."""
    if data["final_loss"] is None or not math.isfinite(data["final_loss"]):
        fail("training the GMM policy with your gmm_log_prob gave a non-finite loss",
             expected="a finite negative log-likelihood", got=data["final_loss"],
             hint="both unit checks above should pass first")
    judge_success(data, SUCCESS_MIN, "the GMM policy",
                  hint="the reference solution passes with this budget; make both unit checks pass first")


# ====================================================================== stand-ins
# Where a check reaches the functions below and the student's fails its own check, it runs with the
# reference solution's instead (autograder.core.install_stand_ins, from solutions/: the instructor's
# grading), so one mistake costs one exercise; without solutions/ it runs the student's own and says so.

USES: dict[str, tuple[str, ...]] = {"gmm_integration": ("gmm_log_prob", "gmm_sample")}
"""which earlier exercises each check may run with a stand-in for"""

# ====================================================================== registry

CHECKS: dict[str, Check] = {
    "gmm_log_prob": Check("gmm_log_prob", ("gmm_log_prob",), probe_gmm_log_prob, judge_gmm_log_prob,
                          uses_expected=False, points=4),
    "gmm_sample": Check("gmm_sample", ("gmm_sample",), probe_gmm_sample, judge_gmm_sample, uses_expected=False,
                        points=3),
    "gmm_integration": Check("gmm_integration", ("gmm_log_prob", "gmm_sample"), probe_gmm_integration,
                             judge_gmm_integration, cases=("visible",), uses_expected=False, points=3, measured=13.0),
}
install_stand_ins(CHECKS, NOTEBOOK, USES)


# ====================================================================== the notebook's front ends

check_gmm_log_prob = front_end(CHECKS, "gmm_log_prob", NOTEBOOK,
    "Check a student's ``gmm_log_prob(logits (B,K), means (B,K,D), log_stds (B,K,D), act (B,D)) -> (B,)``.")
check_gmm_sample = front_end(CHECKS, "gmm_sample", NOTEBOOK,
    "Check a student's ``gmm_sample(logits (B,K), means (B,K,D), log_stds (B,K,D), generator) -> (B, D)``.")
check_gmm_integration = front_end(CHECKS, "gmm_integration", NOTEBOOK,
    "Train a GMM policy with the student's two functions and require the success threshold.",
    SUCCESS_MIN, lambda data: f"modes {data['modes']}")
