"""Wrong answers to notebook 07 (action chunks), each a mistake edited into a reference cell (``wrong/__init__.py``)."""

from __future__ import annotations

from autograder import checks_07
from wrong.build import Wrong, edited, solution_path

NOTEBOOK = "07_pusht"
SOLUTION, CHECKS = solution_path(NOTEBOOK), checks_07.CHECKS
UNITS = ("chunk_demos", "receding_horizon_step")
MINIMUM, NEIGHBOURS = 5, False


_w = edited(SOLUTION)


_C, _R = "chunk_demos", "receding_horizon_step"
_RETURN = "    return obs[past].reshape(N, -1), act[future].reshape(N, -1)"
_PAST = "past = t[:, None] - torch.arange(obs_horizon - 1, -1, -1)[None, :]"
_REPLAN = "replan = start | (k >= action_horizon)"

CORPUS: tuple[Wrong, ...] = (
    # ---------------------------------------------------------------- chunk_demos
    _w("history_off_by_one", _C, "off by one", (_PAST, "past = t[:, None] - torch.arange(obs_horizon, 0, -1)[None, :]")),
    _w("chunk_off_by_one", _C, "off by one",
       ("future = t[:, None] + torch.arange(pred_horizon)[None, :]",
        "future = t[:, None] + torch.arange(1, pred_horizon + 1)[None, :]")),
    _w("history_zero_padding", _C, "padded with zeros",
       (_RETURN, "    inside = (t[:, None] - torch.arange(obs_horizon - 1, -1, -1)[None, :]) >= first[:, None]\n"
                 "    return (obs[past] * inside[..., None]).reshape(N, -1), act[future].reshape(N, -1)")),
    _w("chunk_zero_padding", _C, "padded with zeros",
       (_RETURN, "    inside = (t[:, None] + torch.arange(pred_horizon)[None, :]) <= last[:, None]\n"
                 "    return obs[past].reshape(N, -1), (act[future] * inside[..., None]).reshape(N, -1)")),
    _w("history_newest_first", _C, "reverse order", (_PAST, "past = t[:, None] - torch.arange(obs_horizon)[None, :]")),
    _w("history_padded_at_the_wrong_end", _C, "padded wrongly before the episode's first step",
       ("past = torch.maximum(past, first[:, None])", "past = torch.where(past < first[:, None], last[:, None], past)")),
    _w("chunk_padded_with_the_first_action", _C, "padded wrongly past the episode's last step",
       ("future = torch.minimum(future, last[:, None])",
        "future = torch.where(future > last[:, None], first[:, None], future)")),
    _w("history_crosses_episodes", _C, "neighbouring episode",
       ("past = torch.maximum(past, first[:, None])", "past = past.clamp(min=0)")),
    _w("chunk_crosses_episodes", _C, "neighbouring episode",
       ("future = torch.minimum(future, last[:, None])", "future = future.clamp(max=N - 1)")),
    _w("history_flattened_dim_major", _C, "dimension by dimension",
       (_RETURN, "    return obs[past].transpose(1, 2).reshape(N, -1), act[future].reshape(N, -1)")),
    _w("chunk_flattened_dim_major", _C, "dimension by dimension",
       (_RETURN, "    return obs[past].reshape(N, -1), act[future].transpose(1, 2).reshape(N, -1)")),
    _w("not_flattened", _C, "flatten each row", (_RETURN, "    return obs[past], act[future]")),
    _w("obs_and_act_swapped", _C, "hold the actions", (_RETURN, "    return act[past].reshape(N, -1), obs[future].reshape(N, -1)")),
    # ---------------------------------------------------------------- receding_horizon_step
    _w("executes_the_whole_chunk", _R, "more of each chunk than action_horizon",
       (_REPLAN, "replan = start | (k >= plan.shape[1])")),
    _w("replans_every_step", _R, "at every step", (_REPLAN, "replan = torch.ones_like(start)")),
    _w("executes_one_action_too_many", _R, "one too many", (_REPLAN, "replan = start | (k > action_horizon)")),
    _w("start_history_zero_padded", _R, "padded with zeros",
       ("obs[:, None, :].expand_as(history)",
        "torch.cat([torch.zeros_like(history[:, 1:]), obs[:, None, :]], dim=1)")),
    _w("start_history_ignored", _R, "keeps what was passed in",
       ("history = torch.where(start[:, None, None], obs[:, None, :].expand_as(history), shifted)", "history = shifted")),
    _w("plans_from_the_stale_history", _R, "before the newest observation",
       ("    B = obs.shape[0]\n", "    B = obs.shape[0]\n    stale = history.clone()\n"),
       ("chunk_fn(history[replan].reshape(n, -1))",
        "chunk_fn(torch.where(start[:, None, None], obs[:, None, :].expand_as(stale), stale)[replan].reshape(n, -1))")),
    _w("step_history_newest_first", _R, "newest first",
       ("shifted = torch.cat([history[:, 1:], obs[:, None, :]], dim=1)",
        "shifted = torch.cat([obs[:, None, :], history[:, :-1]], dim=1)")),
    _w("step_history_flattened_dim_major", _R, "dimension by dimension",
       ("chunk_fn(history[replan].reshape(n, -1))", "chunk_fn(history[replan].transpose(1, 2).reshape(n, -1))")),
    _w("history_not_flattened", _R, "flatten", ("chunk_fn(history[replan].reshape(n, -1))", "chunk_fn(history[replan])")),
    _w("counter_not_advanced", _R, "never advances", ("return action, history, plan, k + 1", "return action, history, plan, k")),
    _w("returns_the_history_flattened", _R, "the history returned at step 0 is not a tensor of the shape it came in",
       ("return action, history, plan, k + 1", "return action, history.reshape(B, -1), plan, k + 1")),
    _w("skips_the_first_action", _R, "skips each plan's first action",
       ("action = plan[torch.arange(B), k]", "action = plan[torch.arange(B), (k + 1).clamp(max=plan.shape[1] - 1)]")),
    # any stacking order of the replanning episodes is right, as long as each plan goes back to its own episode
    _w("plans_stacked_in_one_order_written_back_in_another", _R, "another episode's plan",
       ("chunk_fn(history[replan].reshape(n, -1))", "chunk_fn(history[replan].flip(0).reshape(n, -1))")),
)

RIGHT: dict[str, dict[str, str]] = {
    "chunk_demos_loops": {_C: '''
import torch


def chunk_demos(obs, act, episode_starts, obs_horizon, pred_horizon):
    N = obs.shape[0]
    bounds = episode_starts.tolist() + [N]
    xs, ys = [], []
    for e in range(len(bounds) - 1):
        lo, hi = bounds[e], bounds[e + 1] - 1
        for t in range(lo, hi + 1):
            xs.append(torch.cat([obs[max(lo, t - j)] for j in reversed(range(obs_horizon))]))
            ys.append(torch.cat([act[min(hi, t + j)] for j in range(pred_horizon)]))
    return torch.stack(xs), torch.stack(ys)
'''},
    "chunk_demos_searchsorted": {_C: '''
import torch


def chunk_demos(obs, act, episode_starts, obs_horizon, pred_horizon):
    N = obs.shape[0]
    t = torch.arange(N)
    e = torch.searchsorted(episode_starts, t, right=True) - 1        # the episode of each step
    first = episode_starts[e]
    last = torch.cat([episode_starts[1:] - 1, torch.tensor([N - 1])])[e]
    hist = torch.stack([torch.clamp(t - obs_horizon + 1 + j, min=first) for j in range(obs_horizon)], dim=1)
    fut = torch.stack([torch.minimum(t + j, last) for j in range(pred_horizon)], dim=1)
    return obs[hist].flatten(1), act[fut].flatten(1)
'''},
    "receding_horizon_step_loops": {_R: '''
import torch


def receding_horizon_step(obs, history, plan, k, chunk_fn, action_horizon):
    history, plan, k = history.clone(), plan.clone(), k.clone()
    actions = []
    for b in range(obs.shape[0]):
        if k[b] < 0:
            history[b] = obs[b].expand_as(history[b])
        else:
            history[b] = torch.cat([history[b, 1:], obs[b:b + 1]])
        if k[b] < 0 or k[b] >= action_horizon:
            plan[b] = chunk_fn(history[b].reshape(1, -1)).reshape(plan.shape[1:])   # one call per episode
            k[b] = 0
        actions.append(plan[b, k[b]])
        k[b] += 1
    return torch.stack(actions), history, plan, k
'''},
    "receding_horizon_step_roll": {_R: '''
import torch


def receding_horizon_step(obs, history, plan, k, chunk_fn, action_horizon):
    new = (k == -1)
    history = torch.roll(history, shifts=-1, dims=1).clone()
    history[:, -1] = obs
    history[new] = obs[new].unsqueeze(1).repeat(1, history.shape[1], 1)
    k = k.clone()
    k[new] = action_horizon                                   # a new episode is "due" like a finished plan
    due = k >= action_horizon
    plan = plan.clone()
    if due.any():
        idx = due.nonzero().squeeze(1)
        plan[idx] = chunk_fn(history[idx].flatten(1)).view(len(idx), *plan.shape[1:])
        k[idx] = 0
    return plan[torch.arange(len(k)), k], history, plan, k + 1
'''},
    # the contract fixes which histories chunk_fn gets in its one call, not the order of the replanning episodes
    "receding_horizon_step_reversed_stack": {_R: '''
import torch


def receding_horizon_step(obs, history, plan, k, chunk_fn, action_horizon):
    B = obs.shape[0]
    start = k < 0
    history = torch.where(start[:, None, None], obs[:, None, :].expand_as(history),
                          torch.cat([history[:, 1:], obs[:, None, :]], dim=1))
    replan = start | (k >= action_horizon)
    k = torch.where(replan, torch.zeros_like(k), k)
    rows = torch.nonzero(replan).squeeze(1).flip(0)                           # the last episode first
    plan = plan.clone()
    if len(rows):
        plan[rows] = chunk_fn(history[rows].reshape(len(rows), -1)).reshape(len(rows), *plan.shape[1:])
    return plan[torch.arange(B), k], history, plan, k + 1
'''},
    "receding_horizon_step_new_episodes_first": {_R: '''
import torch


def receding_horizon_step(obs, history, plan, k, chunk_fn, action_horizon):
    history, plan, k = history.clone(), plan.clone(), k.clone()
    new = torch.nonzero(k < 0).flatten().tolist()
    due = torch.nonzero(k >= action_horizon).flatten().tolist()
    for b in range(len(k)):
        history[b] = obs[b].expand_as(history[b]) if b in new else torch.cat([history[b, 1:], obs[b:b + 1]])
    rows = new + due                                          # the episodes that start, then those whose plan ran out
    if rows:
        chunks = chunk_fn(torch.stack([history[b].flatten() for b in rows]))
        for i, b in enumerate(rows):
            plan[b] = chunks[i].view(plan.shape[1:])
            k[b] = 0
    action = torch.stack([plan[b, k[b]] for b in range(len(k))])
    return action, history, plan, k + 1
'''},
}
