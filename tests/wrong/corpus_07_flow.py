"""Wrong answers to notebook 07 (flow matching), each a mistake edited into a reference cell (``wrong/__init__.py``)."""

from __future__ import annotations

from autograder import checks_07_flow
from wrong.build import Wrong, edited, solution_path

NOTEBOOK = "07_pusht"
SOLUTION, CHECKS = solution_path(NOTEBOOK), checks_07_flow.CHECKS
UNITS = ("flow_matching_loss", "flow_sample")
MINIMUM, NEIGHBOURS = 8, False


_w = edited(SOLUTION)


_L, _S = "flow_matching_loss", "flow_sample"
_A0 = "a0 = torch.randn(act.shape, generator=generator)"
_TAU = "tau = torch.rand((B,), generator=generator)"
_T = "t = tau.view(B, *[1] * (act.dim() - 1))"
_PATH = "a_tau = t * act + (1 - t) * a0"
_CALL = "v = v_model(obs, a_tau, tau)"
_RET = "return ((v - (act - a0)) ** 2).reshape(B, -1).sum(-1).mean()"
_START = "a = torch.randn((B, act_dim), generator=generator)"
_LOOP = "for k in range(n_steps):"
_TIME = "tau = torch.full((B,), k / n_steps)"
_STEP = "a = a + dt * v_model(obs, a, tau)"

CORPUS: tuple[Wrong, ...] = (
    # ---------------------------------------------------------------- flow_matching_loss
    _w("path_reversed", _L, "backwards in time", (_PATH, "a_tau = (1 - t) * act + t * a0")),
    _w("target_a0_minus_a", _L, "a0 - a", (_RET, "return ((v - (a0 - act)) ** 2).reshape(B, -1).sum(-1).mean()")),
    _w("tau_not_broadcast", _L, "broadcast", (_T, "t = tau")),
    _w("tau_broadcast_for_actions_only", _L, "chunk", (_T, "t = tau[:, None]")),
    _w("loss_global_rng", _L, "global random generator",
       (_A0, "a0 = torch.randn(act.shape)"), (_TAU, "tau = torch.rand((B,))")),
    _w("mean_over_all_elements", _L, "mean over all elements", (_RET, "return ((v - (act - a0)) ** 2).mean()")),
    _w("tau_drawn_per_element", _L, "per element",
       (_TAU, "tau_e = torch.rand(act.shape, generator=generator)\n    tau = tau_e.reshape(B, -1)[:, 0]"),
       (_T, "t = tau_e")),
    _w("variance_preserving_mixing", _L, "wrong mixing", (_PATH, "a_tau = t.sqrt() * act + (1 - t).sqrt() * a0")),
    _w("noise_not_scaled_down", _L, "wrong mixing", (_PATH, "a_tau = t * act + a0")),
    _w("v_model_given_one_minus_tau", _L, "wrong tau", (_CALL, "v = v_model(obs, a_tau, 1 - tau)")),
    _w("v_model_given_the_broadcast_tau", _L, "wrong tau", (_CALL, "v = v_model(obs, a_tau, t)")),
    _w("v_model_given_integer_times", _L, "wrong tau", (_CALL, "v = v_model(obs, a_tau, (tau * 1000).long())")),
    _w("tau_drawn_first", _L, "other order",
       (f"{_A0}                # (B, ...) noise, the path's start\n    {_TAU}",
        f"{_TAU}\n    {_A0}")),
    _w("one_tau_for_the_batch", _L, "one tau for the whole batch",
       (_TAU, "tau = torch.rand((1,), generator=generator).expand(B)")),
    _w("target_the_action", _L, "target is the action", (_RET, "return ((v - act) ** 2).reshape(B, -1).sum(-1).mean()")),
    _w("summed_over_the_batch", _L, "B times", (_RET, "return ((v - (act - a0)) ** 2).sum()")),
    _w("uniform_noise", _L, "uniform", (_A0, "a0 = torch.rand(act.shape, generator=generator)")),
    _w("detached", _L, "not connected",
       (_RET, "return ((v - (act - a0)) ** 2).reshape(B, -1).sum(-1).mean().detach()")),
    # ---------------------------------------------------------------- flow_sample
    _w("time_reversed", _S, "backwards in time", (_TIME, "tau = torch.full((B,), 1 - k / n_steps)")),
    _w("integrates_from_one_to_zero", _S, "backwards in time", (_LOOP, "for k in reversed(range(n_steps)):")),
    _w("one_step_too_many", _S, "one too many", (_LOOP, "for k in range(n_steps + 1):")),
    _w("one_step_too_few", _S, "off by one", (_LOOP, "for k in range(1, n_steps):")),
    _w("linspace_times", _S, "off by one",
       (_LOOP, "for k, s in enumerate(torch.linspace(0, 1, n_steps).tolist()):"), (_TIME, "tau = torch.full((B,), s)")),
    _w("fresh_noise_per_step", _S, "fresh noise",
       (_STEP, "a = a + dt * v_model(obs, a, tau) + 0.1 * dt ** 0.5 * torch.randn(a.shape, generator=generator)")),
    _w("sample_global_rng", _S, "global random generator", (_START, "a = torch.randn((B, act_dim))")),
    _w("starts_from_zeros", _S, "zeros", (_START, "a = torch.zeros((B, act_dim))")),
    _w("time_at_the_end_of_the_step", _S, "end of each step", (_TIME, "tau = torch.full((B,), (k + 1) / n_steps)")),
    _w("no_step_size", _S, "dt = 1 / n_steps", (_STEP, "a = a + v_model(obs, a, tau)")),
    _w("tau_a_python_float", _S, "wrong tau", (_TIME, "tau = k / n_steps")),
    _w("tau_of_shape_B_1", _S, "wrong tau", (_TIME, "tau = torch.full((B, 1), k / n_steps)")),
    _w("step_index_as_time", _S, "step index", (_TIME, "tau = torch.full((B,), float(k))")),
    _w("heun_steps", _S, "not Euler",
       (_STEP, "v = v_model(obs, a, tau)\n        guess = a + dt * v\n"
               "        a = a + dt / 2 * (v + v_model(obs, guess, torch.full((B,), (k + 1) / n_steps)))")),
)

RIGHT: dict[str, dict[str, str]] = {
    "loss_lerp": {_L: '''
import torch


def flow_matching_loss(v_model, obs, act, generator=None):
    B = act.shape[0]
    a0 = torch.randn(act.shape, generator=generator)
    tau = torch.rand((B,), generator=generator)
    a_tau = torch.lerp(a0, act, tau.reshape(-1, *([1] * (act.ndim - 1))))     # a0 + tau (act - a0)
    err = v_model(obs, a_tau, tau) - (act - a0)
    return err.pow(2).flatten(1).sum(dim=1).mean()
'''},
    "loss_tau_drawn_as_a_column": {_L: '''
import torch


def flow_matching_loss(v_model, obs, act, generator=None):
    B = act.shape[0]
    a0 = torch.randn(act.shape, generator=generator)
    tau = torch.rand((B,) + (1,) * (act.dim() - 1), generator=generator)     # (B, 1) or (B, 1, 1): the same draws
    a_tau = tau * act + (1 - tau) * a0
    v = v_model(obs, a_tau, tau.reshape(B))
    return torch.nn.functional.mse_loss(v, act - a0, reduction="sum") / B
'''},
    "loss_unsqueeze_and_a_loop": {_L: '''
import torch


def flow_matching_loss(v_model, obs, act, generator=None):
    B = act.shape[0]
    a0 = torch.randn(act.shape, generator=generator)
    tau = torch.rand((B,), generator=generator)
    t = tau
    while t.dim() < act.dim():
        t = t.unsqueeze(-1)
    target = act - a0
    v = v_model(obs, a0 + t * target, tau)
    total = 0.0
    for b in range(B):                                                           # one row at a time
        total = total + ((v[b] - target[b]) ** 2).sum()
    return total / B
'''},
    "sample_vectorised_times": {_S: '''
import torch


def flow_sample(v_model, obs, act_dim, n_steps, generator=None):
    B = obs.shape[0]
    a = torch.randn((B, act_dim), generator=generator)
    times = torch.arange(n_steps, dtype=torch.float32) / n_steps                  # (n_steps,) 0, 1/n, ...
    for tau in times:
        a = a + v_model(obs, a, tau.expand(B)) / n_steps
    return a
'''},
    "sample_linspace_grid": {_S: '''
import torch


def flow_sample(v_model, obs, act_dim, n_steps, generator=None):
    B = obs.shape[0]
    x = torch.randn((B, act_dim), generator=generator)
    grid = torch.linspace(0.0, 1.0, n_steps + 1)                                  # n_steps + 1 points, n_steps steps
    for t0, t1 in zip(grid[:-1], grid[1:]):
        x = x + (t1 - t0) * v_model(obs, x, torch.ones(B) * t0)
    return x
'''},
    "sample_in_place_with_a_running_time": {_S: '''
import torch


@torch.no_grad()
def flow_sample(v_model, obs, act_dim, n_steps, generator=None):
    B = obs.shape[0]
    a = torch.randn((B, act_dim), generator=generator)
    dt, tau = 1.0 / n_steps, 0.0
    for _ in range(n_steps):
        a.add_(v_model(obs, a, torch.full((B,), tau, dtype=torch.float32)), alpha=dt)
        tau += dt
    return a
'''},
}
