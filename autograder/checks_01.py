"""Checks of notebook 01 (behavior cloning): ``mse_bc_loss``, ``fit`` and their integration.

Each ``check_<name>(...)`` runs a probe (calls the student's functions on inputs
chosen here and returns plain data) and a judge (raises ``AssertionError`` with
what was expected, what came back and a hint). The notebook's test cells and
``nbgrader`` call ``check_<name>`` in-process; ``course-il grade`` runs the
probes in a sandboxed child process and the judges in the parent.

Nothing here computes the answers: values are compared with the reference
data in ``autograder/expected/01_behavior_cloning.json`` (the probes run on
``solutions/`` by ``course-il assign``) and with properties — zero loss for a
perfect policy, gradients that reach the parameters, a learning rate of zero
that leaves the parameters alone, and so on. The loss that ``fit`` is tested
with is a Huber loss of the check's own, so ``fit`` is graded independently of
the student's ``mse_bc_loss``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from torch import nn

from autograder.core import (Check, allclose, as_floats, close, fail, front_end, install_stand_ins, integration_probe,
                             isolated_rng, judge_success, loss_record, plain, probe_seed, recipe_budget,
                             require_expected, seeded_parameters, type_name, unchanged, warm_checks)
from course_il.recipe import FAST

NOTEBOOK = "01_behavior_cloning"

# ====================================================================== shared


class _ProbeNet(nn.Module):
    """The check's own policy: obs (B, O) -> act (B, D), weights drawn from a NumPy seed.

    NumPy's generators are stable across versions, so the inputs and weights,
    and hence the expected values, do not move when torch is upgraded.
    """

    def __init__(self, obs_dim: int, act_dim: int, seed: int, hidden: int = 8):
        super().__init__()
        self.l1 = nn.Linear(obs_dim, hidden)
        self.l2 = nn.Linear(hidden, act_dim)
        seeded_parameters(self, seed, std=0.6)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.l2(torch.tanh(self.l1(obs)))  # (B, D)


def _inputs(batch: int, obs_dim: int, act_dim: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    rng = np.random.default_rng(probe_seed(seed + 1000))
    obs = torch.from_numpy(rng.normal(size=(batch, obs_dim)).astype(np.float32))
    act = torch.from_numpy(rng.uniform(-1.0, 1.0, size=(batch, act_dim)).astype(np.float32))
    return obs, act


def _grads(net: nn.Module) -> dict[str, Any]:
    return {name: (None if p.grad is None else plain(p.grad)) for name, p in net.named_parameters()}



# ====================================================================== mse_bc_loss

# case -> (B, O, D, seed). Shapes keep the factors of typical mistakes apart:
# mean over all elements is 1/D, a sum over the batch B, swapped axes B/D.
_LOSS_CASES: dict[str, dict[str, tuple[int, int, int, int]]] = {
    "visible": {"main": (6, 4, 4, 11), "batch_of_one": (1, 4, 3, 12), "one_action_dim": (5, 4, 1, 13)},
    "hidden": {
        "main": (5, 3, 3, 21),
        "batch_of_one": (1, 2, 4, 22),
        "one_action_dim": (7, 3, 1, 23),
        "wide": (4, 6, 5, 24),
    },
}


def _probe_loss_once(mse_bc_loss: Callable[..., Any], batch: int, obs_dim: int, act_dim: int, seed: int,
                     perfect: bool = False) -> dict[str, Any]:
    net = _ProbeNet(obs_dim, act_dim, seed)
    obs, act = _inputs(batch, obs_dim, act_dim, seed)
    if perfect:  # a policy that reproduces the demonstrated actions exactly
        with torch.no_grad():
            act = net(obs).clone()
    kept = unchanged(obs, act)
    out = mse_bc_loss(net, obs, act)
    rec: dict[str, Any] = {"B": batch, "O": obs_dim, "D": act_dim}
    if isinstance(out, torch.Tensor):  # read before loss_record's backward
        rec.update(dtype=str(out.dtype).replace("torch.", ""), has_grad_fn=out.grad_fn is not None,
                   values=plain(out.detach().reshape(-1).double()[:64]))
    rec.update(loss_record(out, net, grads=_grads))  # the gradients' values, which the judge compares
    rec["inputs_unchanged"] = kept()
    return rec


def probe_mse_bc_loss(mse_bc_loss: Callable[..., Any], hidden: bool = False) -> dict[str, Any]:
    """Calls ``mse_bc_loss`` on the seeded cases of ``_LOSS_CASES`` and on a perfect policy."""
    case = "hidden" if hidden else "visible"
    data: dict[str, Any] = {}
    with isolated_rng(0):
        for name, (b, o, d, seed) in _LOSS_CASES[case].items():
            data[name] = _probe_loss_once(mse_bc_loss, b, o, d, seed)
        b, o, d, seed = _LOSS_CASES[case]["main"]
        data["perfect_policy"] = _probe_loss_once(mse_bc_loss, b, o, d, seed + 100, perfect=True)
    return data


_RATIO_DIAGNOSES: tuple[tuple[Callable[[int, int], float], str], ...] = (
    (lambda b, d: 1.0 / d, "your value is 1/D of the expected one: you averaged over all B*D elements "
                           "(like F.mse_loss); sum the squared error over the action dimensions, then average over the batch"),
    (lambda b, d: float(b), "your value is B times the expected one: you summed over the batch; average over the B samples"),
    (lambda b, d: b / d, "your value is B/D times the expected one: the reductions are on the wrong axes; "
                         "sum over the action dimension (dim=-1), average over the batch (dim=0)"),
    (lambda b, d: float(b * d) if d > 1 else float("nan"), "your value is B*D times too big: you took the total instead of the batch mean"),
    (lambda b, d: 0.5, "your value is half the expected one: the loss is the plain squared error, without a factor 1/2"),
)


def _judge_loss_value(name: str, got: dict[str, Any], exp: dict[str, Any]) -> None:
    b, d = got["B"], got["D"]
    if close(got.get("value"), exp["value"], rtol=1e-5, atol=1e-7):
        return
    value, ref = got.get("value"), exp["value"]
    hint = "compute ((policy(obs) - act) ** 2), sum it over the action dimensions, average over the batch"
    if value is not None and ref:
        ratio = value / ref
        for factor, text in _RATIO_DIAGNOSES:
            f = factor(b, d)
            if np.isfinite(f) and abs(ratio - f) <= 1e-4 * f:
                hint = text
                break
        else:
            if value < 0:
                hint = "a squared error cannot be negative: check the order and the square of (policy(obs) - act)"
    fail(f"mse_bc_loss gives the wrong value on a batch of B={b} states, D={d} action dims ({name} case)",
         expected=ref, got=value, hint=hint)


def judge_mse_bc_loss(data: dict[str, Any], expected: dict[str, Any] | None, hidden: bool = False) -> None:
    """Verdict on ``probe_mse_bc_loss`` data; ``expected`` is the same probe's data for the reference."""
    require_expected(expected, "judge_mse_bc_loss")
    main = data["main"]
    b, d = main["B"], main["D"]
    # 1. the kind of value: a 0-dim tensor on the autograd graph
    if main["type"] != "torch.Tensor":
        what = {"float": "a Python float (did you call .item()?)",
                "numpy.ndarray": "a NumPy array (did you call .numpy()?)"}.get(main["type"], main["type"])
        fail("mse_bc_loss must return a torch tensor (a scalar one, so that loss.backward() works)",
             expected="torch.Tensor of shape ()", got=what,
             hint="stay in torch all the way: no .item(), .numpy() or float() on the loss")
    if main["shape"] != []:
        shape = tuple(main["shape"])
        hint = "reduce to a single number: sum over the action dimensions, then .mean() over the batch"
        if shape == (b,):
            hint = "you return one loss per sample: average them over the batch with .mean()"
        elif shape == (b, d):
            hint = "you return the elementwise squared errors: sum over dim=-1, then average over the batch"
        elif shape == (1,):
            hint = "a shape (1,) tensor is not a scalar: .mean() and .sum() without keepdim give shape ()"
        fail(f"mse_bc_loss must return a scalar (0-dim) tensor for a batch of B={b}, D={d}",
             expected="shape ()", got=f"shape {shape}", hint=hint)
    if not main["requires_grad"] or main.get("grads") is None or all(g is None for g in main["grads"].values()):
        fail("the loss is not connected to the policy's parameters, so loss.backward() cannot train the policy",
             expected="a loss computed from policy(obs) with torch operations (requires_grad=True)",
             got=f"requires_grad={main['requires_grad']}" + (f" ({main['backward_error']})" if main.get("backward_error") else ""),
             hint=".detach(), .item(), torch.tensor(...) or a NumPy round trip cuts the autograd graph; "
                  "compute the loss from policy(obs) with torch operations only")
    # 2. inputs are the caller's data: never modified
    for name, rec in data.items():
        if not rec["inputs_unchanged"]:
            fail("mse_bc_loss changed its inputs obs or act in place",
                 expected="obs and act unchanged after the call", got="modified",
                 hint="avoid in-place operations on the inputs (act -= ..., obs.add_(...)); build new tensors")
    # 3. the value, then the edge cases
    _judge_loss_value("main", main, expected["main"])
    perfect = data["perfect_policy"]
    if not close(perfect.get("value"), 0.0, rtol=0.0, atol=1e-8):
        fail("when the policy reproduces the demonstrated actions exactly (policy(obs) == act), the loss must be 0",
             expected=0.0, got=perfect.get("value"),
             hint="the loss compares policy(obs) with act: check that you use both and square their difference")
    for name in data:
        if name in ("main", "perfect_policy"):
            continue
        rec = data[name]
        if rec["type"] != "torch.Tensor" or rec.get("shape") != []:
            fail(f"mse_bc_loss must return a scalar tensor also for B={rec['B']}, D={rec['D']} ({name} case)",
                 expected="torch.Tensor of shape ()", got=f"{rec['type']} of shape {tuple(rec.get('shape') or ())}",
                 hint="avoid .squeeze() and fixed dimension numbers that break when B=1 or D=1; use dim=-1 for the action dims")
        _judge_loss_value(name, rec, expected[name])
    # 4. the gradient is the gradient of this loss
    got_g, exp_g = main["grads"], expected["main"]["grads"]
    for pname, ref in exp_g.items():
        g = got_g.get(pname)
        if g is None or not allclose(g, ref, rtol=1e-4, atol=1e-6):
            fail(f"the loss has the right value but the wrong gradient with respect to the policy parameter `{pname}`",
                 expected="the gradient of mean_b sum_d (policy(obs) - act)^2",
                 got="no gradient" if g is None else "a different gradient",
                 hint="is part of the computation detached or replaced by a constant? compute it directly from policy(obs)")


# ====================================================================== fit

# case -> problem size and fit's arguments. A run of ~60 small steps takes milliseconds.
_FIT_CASES: dict[str, dict[str, Any]] = {
    "visible": {"N": 64, "O": 3, "D": 2, "seed": 31, "n_steps": 60, "batch_size": 16, "lr": 0.02,
                "gen_seeds": (1, 2), "small": (3, 5)},
    "hidden": {"N": 48, "O": 5, "D": 3, "seed": 41, "n_steps": 50, "batch_size": 12, "lr": 0.03,
               "gen_seeds": (7, 8), "small": (4, 3)},
}
_HUBER_DELTA = 0.5


class _RecordingLoss:
    """The check's own loss (Huber, summed over action dims, averaged over the batch).

    It records each value it returns and the parameters it saw, so the probe can
    tell whether ``fit`` used it, stepped the optimizer, and zeroed the gradients.
    """

    def __init__(self) -> None:
        self.values: list[float] = []
        self.snapshots: list[list[torch.Tensor]] = []  # parameters at the first calls
        # (parameters, obs, act) of the latest calls: the final .grad must belong to one of them
        self.recent: list[tuple[list[torch.Tensor], torch.Tensor, torch.Tensor]] = []

    @staticmethod
    def value(policy: nn.Module, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        pred = policy(obs)
        return nn.functional.huber_loss(pred, act, reduction="none", delta=_HUBER_DELTA).sum(dim=-1).mean()

    def __call__(self, policy: nn.Module, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        params = [p.detach().clone() for p in policy.parameters()]
        if len(self.snapshots) < 3:
            self.snapshots.append(params)
        self.recent = [*self.recent[-2:], (params, obs.detach().clone(), act.detach().clone())]
        loss = self.value(policy, obs, act)
        self.values.append(float(loss.detach()))
        return loss


class _RecordingDataset:
    """Stands in for ``course_il.data.Dataset``: ``sample_batch`` draws like the real one and
    records the batch sizes and generators it was asked for."""

    def __init__(self, obs: torch.Tensor, act: torch.Tensor, generator: torch.Generator):
        self.obs, self.act, self.generator = obs, act, generator
        self.batch_sizes: list[Any] = []
        self.generator_is_given: list[bool] = []

    def __len__(self) -> int:
        return len(self.obs)

    def tensors(self) -> tuple[torch.Tensor, torch.Tensor]:
        return self.obs, self.act

    def sample_batch(self, batch_size: int, generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        self.batch_sizes.append(batch_size if isinstance(batch_size, int) else repr(batch_size))
        self.generator_is_given.append(generator is self.generator)
        gen = generator if isinstance(generator, torch.Generator) else None
        idx = torch.randint(0, len(self.obs), (int(batch_size),), generator=gen)
        return self.obs[idx], self.act[idx]


def _fit_problem(case: dict[str, Any]) -> tuple[torch.Tensor, torch.Tensor]:
    rng = np.random.default_rng(probe_seed(case["seed"]))
    obs = rng.normal(size=(case["N"], case["O"])).astype(np.float32)
    w = rng.normal(size=(case["O"], case["D"])).astype(np.float32)
    act = (0.8 * np.tanh(obs @ w)).astype(np.float32)  # a smooth target a small net fits quickly
    return torch.from_numpy(obs), torch.from_numpy(act)


def _is_subsequence(values: list[float | None] | None, recorded: list[float]) -> bool:
    """Each returned loss equals a value loss_fn returned, in order (loss_fn may be called more than once a step)."""
    if values is None:
        return False
    it = iter(recorded)
    return all(v is not None and any(close(v, r, rtol=1e-6, atol=1e-8) for r in it) for v in values)


def _run_fit(fit: Callable[..., Any], case: dict[str, Any], gen_seed: int, n_steps: int, batch_size: int,
             lr: float) -> tuple[dict[str, Any], nn.Module, _RecordingLoss]:
    obs, act = _fit_problem(case)
    net = _ProbeNet(case["O"], case["D"], case["seed"] + 1, hidden=16)
    start = [p.detach().clone() for p in net.parameters()]
    generator = torch.Generator().manual_seed(probe_seed(gen_seed))
    dataset = _RecordingDataset(obs, act, generator)
    loss_fn = _RecordingLoss()
    with isolated_rng(12345):
        out = fit(net, loss_fn, dataset, n_steps, batch_size=batch_size, lr=lr, generator=generator)
    change = float(sum(torch.sum((p.detach() - s) ** 2) for p, s in zip(net.parameters(), start)) ** 0.5)
    rec: dict[str, Any] = {
        "returned_type": type_name(out),
        "length": len(out) if hasattr(out, "__len__") else None,
        "element_types": sorted({type_name(x) for x in out}) if isinstance(out, (list, tuple)) else None,
        # tensors still on the autograd graph (each keeps its step's graph alive), not merely tensors
        "elements_attached": (any(isinstance(x, torch.Tensor) and x.grad_fn is not None for x in out)
                              if isinstance(out, (list, tuple)) else None),
        "losses": as_floats(out),
        "loss_fn_values": loss_fn.values,
        "n_loss_calls": len(loss_fn.values),
        "n_sample_calls": len(dataset.batch_sizes),
        "batch_sizes": sorted({str(b) for b in dataset.batch_sizes}),
        "generator_given": bool(all(dataset.generator_is_given)) if dataset.generator_is_given else None,
        "param_change": change,
    }
    return rec, net, loss_fn


def _final_grad_state(net: nn.Module, loss_fn: _RecordingLoss, case: dict[str, Any]) -> tuple[str, float | None]:
    """Is the gradient left in ``net`` after fit that of the last minibatch only?

    With ``zero_grad`` each step it is (or it is zero/None when zero_grad comes
    after the step); without, it is the sum over all steps.
    """
    grads = [p.grad for p in net.parameters()]
    if all(g is None for g in grads) or all(g is None or not torch.any(g) for g in grads):
        return "zero", None
    best: float | None = None
    for params, obs, act in loss_fn.recent:
        ref = _ProbeNet(case["O"], case["D"], 0, hidden=16)
        with torch.no_grad():
            for p, v in zip(ref.parameters(), params):
                p.copy_(v)
        _RecordingLoss.value(ref, obs, act).backward()
        den = sum(torch.sum(r.grad ** 2) for r in ref.parameters())
        if not den > 0:
            continue
        for sign, state in ((1.0, "last_batch"), (-1.0, "negated")):
            num = sum(torch.sum((g - sign * r.grad) ** 2) for g, r in zip(grads, ref.parameters()) if g is not None)
            rel = float((num / den) ** 0.5)
            if rel < 1e-4:
                return state, rel
            best = rel if best is None else min(best, rel)
    return "other", best


def _unit_step_fraction(loss_fn: _RecordingLoss, lr: float) -> float | None:
    """Fraction of parameters whose 2nd update has size exactly ``lr``.

    A fresh Adam's first step moves every parameter by lr * g / (|g| + eps) ~ +-lr;
    a persistent Adam's second step does so only where g1 and g2 happen to agree.
    Near 1 means the optimizer was re-created for each step.
    """
    if len(loss_fn.snapshots) < 3 or lr <= 0:
        return None
    before, after = loss_fn.snapshots[1], loss_fn.snapshots[2]
    delta = torch.cat([(a - b).reshape(-1) for a, b in zip(after, before)]).abs().double()
    moved = delta[delta > 0]
    if moved.numel() == 0:
        return None
    return float(torch.mean((torch.abs(moved / lr - 1.0) < 1e-3).double()))


def probe_fit(fit: Callable[..., Any], hidden: bool = False) -> dict[str, Any]:
    """Runs ``fit`` on a seeded regression problem with the check's Huber loss and a recording dataset."""
    with isolated_rng(0):  # the probe's own nets draw their default init from the global RNG
        return _probe_fit(fit, _FIT_CASES["hidden" if hidden else "visible"])


def _probe_fit(fit: Callable[..., Any], case: dict[str, Any]) -> dict[str, Any]:
    seed_a, seed_b = case["gen_seeds"]
    n, bs, lr = case["n_steps"], case["batch_size"], case["lr"]
    main, net, loss_fn = _run_fit(fit, case, seed_a, n, bs, lr)
    main["final_grad"], main["final_grad_rel_diff"] = _final_grad_state(net, loss_fn, case)
    main["unit_step_fraction"] = _unit_step_fraction(loss_fn, lr)
    repeat, _, _ = _run_fit(fit, case, seed_a, n, bs, lr)
    other, _, _ = _run_fit(fit, case, seed_b, n, bs, lr)
    zero_lr, _, _ = _run_fit(fit, case, seed_a, 5, bs, 0.0)
    small_steps, small_bs = case["small"]
    small, _, _ = _run_fit(fit, case, seed_a, small_steps, small_bs, lr)
    return {
        "args": {"n_steps": n, "batch_size": bs, "lr": lr},
        "main": main,
        "repeat_losses": repeat["losses"],
        "other_seed_losses": other["losses"],
        "zero_lr": {"param_change": zero_lr["param_change"], "length": zero_lr["length"]},
        "small": {"n_steps": small_steps, "batch_size": small_bs, "length": small["length"],
                  "batch_sizes": small["batch_sizes"], "n_sample_calls": small["n_sample_calls"]},
    }


def judge_fit(data: dict[str, Any], expected: dict[str, Any] | None, hidden: bool = False) -> None:
    """Verdict on ``probe_fit`` data; ``expected`` is the same probe's data for the reference ``fit``."""
    require_expected(expected, "judge_fit")
    args, main = data["args"], data["main"]
    n, bs, lr = args["n_steps"], args["batch_size"], args["lr"]
    # 1. what comes back: a list of n_steps Python floats
    if main["returned_type"] != "list":
        fail("fit must return a list of the losses (one Python float per step)",
             expected="list", got=main["returned_type"],
             hint="collect the losses in a list: losses.append(loss.item()) inside the loop, then return losses")
    if main["length"] != n:
        fail(f"fit must return one loss per gradient step (n_steps={n})",
             expected=f"{n} losses", got=f"{main['length']} losses",
             hint="run the loop exactly n_steps times and append one loss each time (inside the loop)")
    if main["element_types"] != ["float"]:
        hint = "append loss.item() (a Python float)"
        if main.get("elements_attached"):
            hint = ("append loss.item(), not the tensor: a list of loss tensors keeps every step's autograd graph "
                    "alive (memory grows with n_steps)")
        elif "torch.Tensor" in (main["element_types"] or []):
            hint = ("append loss.item(): a detached tensor holds no graph, but it is a tensor, not a number "
                    "(a list of 0-dim tensors prints, compares and saves unlike the floats the caller expects)")
        fail("the losses fit returns must be Python floats", expected="[float, float, ...]",
             got=f"a list of {', '.join(main['element_types'] or ['?'])}", hint=hint)
    # 2. it uses what it is given
    if main["n_loss_calls"] < n:
        fail(f"fit must call the loss_fn it is given in every step: in {n} steps it was called {main['n_loss_calls']} times",
             expected=f"{n} calls of loss_fn(policy, obs, act)", got=f"{main['n_loss_calls']} calls",
             hint="compute loss = loss_fn(policy, obs, act) each step; do not hard-code the MSE (the later notebooks "
                  "pass other losses)")
    if not _is_subsequence(main["losses"], main["loss_fn_values"]):
        fail("the losses fit returns are not the values loss_fn returned at each step",
             expected=main["loss_fn_values"], got=main["losses"],
             hint="record loss.item() of the loss you computed on that step's minibatch, before anything else changes it")
    if main["n_sample_calls"] != n:
        fail(f"fit must draw one minibatch per step with dataset.sample_batch: {main['n_sample_calls']} draws in {n} steps",
             expected=f"{n} calls of dataset.sample_batch(batch_size, generator)", got=f"{main['n_sample_calls']} calls",
             hint="call obs, act = dataset.sample_batch(batch_size, generator) at the top of each step")
    if main["batch_sizes"] != [str(bs)] or data["small"]["batch_sizes"] != [str(data["small"]["batch_size"])]:
        fail("fit must ask sample_batch for batch_size samples",
             expected=f"batch sizes {bs} and {data['small']['batch_size']} (the batch_size arguments)",
             got=f"{', '.join(main['batch_sizes'])} and {', '.join(data['small']['batch_sizes'])}",
             hint="pass fit's batch_size argument on to dataset.sample_batch; do not hard-code it")
    if not main["generator_given"]:
        fail("fit must pass the generator it is given on to dataset.sample_batch",
             expected="dataset.sample_batch(batch_size, generator) with fit's own generator argument",
             got="another generator, or none", hint="the generator makes the minibatches, and so the run, reproducible")
    if data["small"]["length"] != data["small"]["n_steps"]:
        fail(f"with n_steps={data['small']['n_steps']} fit returned {data['small']['length']} losses",
             expected=data["small"]["n_steps"], got=data["small"]["length"], hint="loop over range(n_steps)")
    # 3. it trains
    if not main["param_change"] > 0:
        fail(f"the policy's parameters did not change in {n} steps of fit",
             expected="parameters updated by the optimizer", got="unchanged",
             hint="per step: optimizer.zero_grad(), loss.backward(), optimizer.step(), with the optimizer built on "
                  "policy.parameters()")
    if data["zero_lr"]["param_change"] != 0.0:
        fail("with lr=0 the parameters must stay exactly where they are, but they moved",
             expected="no change", got=f"moved by {data['zero_lr']['param_change']:.3g}",
             hint="pass the lr argument to the optimizer: torch.optim.Adam(policy.parameters(), lr=lr)")
    if main["final_grad"] == "negated":
        fail("the gradient left in the parameters is minus the gradient of the loss: fit climbs the loss instead of "
             "descending it", expected="loss.backward()", got="the gradient of -loss",
             hint="call loss.backward() on the loss itself; the optimizer's step() already goes downhill")
    if main["final_grad"] == "other":
        fail("the gradients accumulate across steps: after fit, the parameters' .grad is not the gradient of the "
             "last minibatch", expected="the last step's gradient only (or zero)",
             got=f"a different gradient (relative difference {main['final_grad_rel_diff']:.3g})",
             hint="call optimizer.zero_grad() in every step, before loss.backward()")
    if main["unit_step_fraction"] is not None and main["unit_step_fraction"] > 0.9:
        fail("every parameter moved by exactly lr in the second step, as in the first step of a brand-new Adam: "
             "the optimizer seems to be created anew in each step", expected="one optimizer for the whole run",
             got=f"{main['unit_step_fraction']:.0%} of the parameters moved by exactly lr",
             hint="create the optimizer once, before the loop; re-creating it resets Adam's running averages")
    losses = np.asarray(main["losses"], dtype=np.float64)
    first, last = float(np.mean(losses[:5])), float(np.mean(losses[-5:]))
    if not (np.all(np.isfinite(losses)) and last < 0.5 * first):
        fail(f"the loss did not go down in {n} steps on a simple regression problem (lr={lr})",
             expected=f"mean of the last 5 losses below half of the first 5 ({first:.4g} -> < {0.5 * first:.4g})",
             got=f"{last:.4g}", hint="check the sign of the update: optimizer.step() after loss.backward()")
    if data["repeat_losses"] != main["losses"]:
        fail("two runs of fit with generators of the same seed gave different losses",
             expected=main["losses"], got=data["repeat_losses"],
             hint="draw all randomness from the generator you are given (pass it to sample_batch)")
    if data["other_seed_losses"] == main["losses"]:
        fail("generators with different seeds gave exactly the same losses: the generator is not used",
             expected="different minibatches for a different seed", got="identical losses",
             hint="pass the generator on to dataset.sample_batch(batch_size, generator)")
    # 4. the whole trajectory: the reference's Adam run, step by step
    ref = expected["main"]["losses"]
    if not allclose(losses, ref, rtol=1e-4, atol=1e-6):
        k = int(np.argmax(~np.isclose(losses, np.asarray(ref), rtol=1e-4, atol=1e-6)))
        fail(f"fit trains, but its losses leave the reference run (Adam, lr={lr}, one step per minibatch) at step {k}",
             expected=f"loss {ref[k]:.6g} at step {k}", got=f"{losses[k]:.6g}",
             hint="one torch.optim.Adam(policy.parameters(), lr=lr) for the whole run; each step: sample, "
                  "loss_fn, zero_grad, backward, step; record the loss of that step's minibatch")


# ====================================================================== integration

ENV_ID = "course_il/ObstacleAvoid-v0"
# The check's budget: the kit's fast recipe (course_il.recipe.FAST: its batch size and learning rate),
# with more steps and fewer evaluation episodes; data and evaluation seeds of its own.
INTEGRATION_RECIPE = FAST.replace(name="check_01", n_steps=2000, n_eval=20, train_seeds=(0,))
INTEGRATION = recipe_budget(INTEGRATION_RECIPE, mix="one",  # one demonstrator (always left)
                            eval_seed=900_000)              # far from the seeds the notebook uses
SUCCESS_MIN = 0.8          # success rate the trained policy must reach
ACTION_ERROR_MAX = 0.05    # mean |pi(s) - a| over the demonstrations after training


def warm() -> None:
    """The integration probe's demonstrations, the expected data and the stand-ins (``core.warm_checks``)."""
    warm_checks(NOTEBOOK, (ENV_ID, INTEGRATION["mix"], INTEGRATION["n_demos"], INTEGRATION["seed"]))


def probe_bc_integration(mse_bc_loss: Callable[..., Any], fit: Callable[..., Any], hidden: bool = False) -> dict[str, Any]:
    """Trains an ``MLPPolicy`` with the student's ``fit`` and ``mse_bc_loss`` on one-demonstrator
    ObstacleAvoid demos (seeded, fixed budget) and evaluates it on seeded episodes (``core.integration_probe``)."""
    from course_il.policies import TorchAgent, policy_for_env

    cfg = INTEGRATION

    def action_error(policy: nn.Module, demos: Any) -> dict[str, Any]:  # an L1 metric of our own, not the loss
        obs, act = demos.tensors()
        with torch.no_grad():
            policy.eval()
            return {"action_error": float(torch.mean(torch.abs(policy(obs) - act)))}

    # the policy seeds its own init: the global RNG is still fresh
    return integration_probe(ENV_ID, cfg, lambda demos: policy_for_env(ENV_ID, hidden=cfg["hidden"], depth=cfg["depth"],
                                                                       seed=cfg["seed"]),
                             mse_bc_loss, fit, TorchAgent, before_eval=action_error)


def judge_bc_integration(data: dict[str, Any], expected: dict[str, Any] | None = None, hidden: bool = False) -> None:
    """The trained policy fits the demonstrations and gets round the course."""
    cfg = data["config"]
    err = data["action_error"]
    if not (np.isfinite(err) and err <= ACTION_ERROR_MAX):
        fail(f"after {cfg['n_steps']} steps of your fit with your mse_bc_loss, the policy does not fit the "
             f"demonstrations ({data['n_transitions']} transitions of one demonstrator)",
             expected=f"mean |policy(obs) - act| <= {ACTION_ERROR_MAX}", got=f"{err:.4g}",
             hint="both unit checks above should pass first; then check that fit really minimises loss_fn")
    judge_success(data, SUCCESS_MIN, "the policy",
                  hint="the reference solution passes with this budget; compare your fit with the hints of Exercise 2")


# ====================================================================== stand-ins
# Where a check reaches the functions below and the student's fails its own check, it runs with the
# reference solution's instead (autograder.core.install_stand_ins, from solutions/: the instructor's
# grading), so one mistake costs one exercise; without solutions/ it runs the student's own and says so.

USES: dict[str, tuple[str, ...]] = {"bc_integration": ("mse_bc_loss", "fit")}
"""which earlier exercises each check may run with a stand-in for"""

# ====================================================================== registry

CHECKS: dict[str, Check] = {
    "mse_bc_loss": Check("mse_bc_loss", ("mse_bc_loss",), probe_mse_bc_loss, judge_mse_bc_loss, points=3),
    "fit": Check("fit", ("fit",), probe_fit, judge_fit, points=4),
    "bc_integration": Check("bc_integration", ("mse_bc_loss", "fit"), probe_bc_integration, judge_bc_integration,
                            cases=("visible",), uses_expected=False, points=3, measured=7.0),
}
install_stand_ins(CHECKS, NOTEBOOK, USES)


# ====================================================================== the notebook's front ends

check_mse_bc_loss = front_end(CHECKS, "mse_bc_loss", NOTEBOOK,
    "Check a student's ``mse_bc_loss(policy, obs (B, O), act (B, D)) -> scalar tensor``.")
check_fit = front_end(CHECKS, "fit", NOTEBOOK,
    "Check a student's ``fit(policy, loss_fn, dataset, n_steps, batch_size, lr, generator) -> list[float]``.")
check_bc_integration = front_end(CHECKS, "bc_integration", NOTEBOOK,
    "Train behavior cloning with the student's two functions and require the success threshold.",
    SUCCESS_MIN, lambda data: f"mean |pi(s) - a| {data['action_error']:.3f}")
