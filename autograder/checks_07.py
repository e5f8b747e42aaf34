"""Checks of notebook 07 (diffusion policy on PushT): the chunk pairs of a dataset, the
receding-horizon executor, and both together replaying the expert on PushT.

Each ``check_<name>(...)`` runs a probe (calls the student's functions on inputs
chosen here and returns plain data) and a judge (raises ``AssertionError`` with
what was expected, what came back and a hint); see ``autograder.core``.

**Values that name their own index.** The probes feed observations whose
entries say where they come from: ``obs[i, j] = 1000 (j + 1) + i + 1`` (row
``i``, dimension ``j``) and ``act[i, j] = -(1000 (j + 1) + i + 1)``. Whatever a
student's function returns can then be read back as *which* rows it took, in
which layout, and where it padded: a zero is a zero padding, a row of the next
episode is a boundary crossed, a transposed layout reads as dimension-major.
The judges compare with the reference data in
``autograder/expected/07_pusht.json`` (the same probes on ``solutions/``, made
by ``course-il assign``) and explain a difference from those decoded indices;
they hold no answer code.

The executor's probe drives ``receding_horizon_step`` through a scripted batch
of episodes that start at different steps, with a recording ``chunk_fn`` whose
chunks encode the newest observation it was shown; it returns the actions and
the calls. Every seed goes through ``autograder.core.probe_seed``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from autograder.core import (Check, call_student, fail, front_end, install_stand_ins, isolated_rng, plain, probe_seed,
                             require_expected, type_name, unchanged, warm_checks)

NOTEBOOK = "07_pusht"


def _record(out: Any) -> dict[str, Any]:
    rec: dict[str, Any] = {"type": type_name(out)}
    if isinstance(out, torch.Tensor):
        rec.update(shape=list(out.shape), floating=bool(out.is_floating_point()),
                   values=plain(out.detach().double().reshape(-1)))
    return rec


# ====================================================================== chunk_demos

# case -> (episode lengths, O, D, To, Tp, seed): short episodes next to long ones, a one-step episode, chunks
# longer than episodes, To = 1 and Tp = 1
_CHUNK_CASES: dict[str, dict[str, tuple[tuple[int, ...], int, int, int, int]]] = {
    "visible": {"main": ((6, 4, 7), 2, 2, 2, 3), "one_step_episode": ((3, 1, 5), 1, 2, 3, 2),
                "long_horizons": ((5, 8), 2, 1, 4, 6), "one_obs_one_act": ((4, 3), 3, 2, 1, 1)},
    "hidden": {"main": ((7, 5, 9, 3), 3, 2, 2, 4), "one_step_episode": ((1, 4, 1, 6), 2, 3, 3, 3),
               "long_horizons": ((6, 2, 10), 1, 2, 5, 8), "one_obs_one_act": ((5, 5), 2, 1, 1, 1),
               "single_episode": ((12,), 4, 2, 3, 5)},
}


def encode(n: int, dims: int, sign: float = 1.0) -> np.ndarray:
    """(n, dims) values that name their own row and dimension: ``sign * (1000 (j + 1) + i + 1)``."""
    return sign * (1000.0 * (np.arange(dims)[None, :] + 1) + np.arange(n)[:, None] + 1)


def decode(values: np.ndarray, n_rows: int, steps: int, dims: int, sign: float = 1.0,
           dim_major: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(rows (n_rows, steps, dims), ok): the row each entry names (-1 where it names none) in the layout
    step-major (``[s0 d0, s0 d1, ..., s1 d0, ...]``) or, with ``dim_major``, the transposed one."""
    v = np.asarray(values, dtype=np.float64).reshape(n_rows, dims, steps) if dim_major else \
        np.asarray(values, dtype=np.float64).reshape(n_rows, steps, dims)
    if dim_major:
        v = v.transpose(0, 2, 1)
    v = sign * v
    j = np.arange(dims)[None, None, :]
    row = v - 1000.0 * (j + 1) - 1
    ok = (np.abs(row - np.round(row)) < 1e-6) & (row >= -0.5) & (row < 999.5)
    return np.where(ok, np.round(row), -1).astype(np.int64), ok


def _chunk_inputs(lengths: tuple[int, ...], O: int, D: int) -> dict[str, Any]:
    n = int(sum(lengths))
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    return {"obs": encode(n, O), "act": encode(n, D, -1.0), "starts": starts}


def probe_chunk_demos(chunk_demos: Callable[..., Any], hidden: bool = False) -> dict[str, Any]:
    """Calls ``chunk_demos`` on the cases of ``_CHUNK_CASES`` (episodes in a seeded order)."""
    data: dict[str, Any] = {}
    with isolated_rng(probe_seed(7)):
        for k, (name, (lengths, O, D, To, Tp)) in enumerate(_CHUNK_CASES["hidden" if hidden else "visible"].items()):
            rng = np.random.default_rng(probe_seed(700 + k + (50 if hidden else 0)))
            lengths = tuple(int(v) for v in rng.permutation(np.asarray(lengths)))
            inp = _chunk_inputs(lengths, O, D)
            obs = torch.tensor(inp["obs"], dtype=torch.float32)
            act = torch.tensor(inp["act"], dtype=torch.float32)
            starts = torch.tensor(inp["starts"], dtype=torch.long)
            kept = unchanged(obs, act, starts)
            out, err = call_student(chunk_demos, obs, act, starts, To, Tp)
            rec: dict[str, Any] = {"lengths": list(lengths), "O": O, "D": D, "To": To, "Tp": Tp}
            if err is not None:
                rec["error"] = err
            elif not isinstance(out, (tuple, list)) or len(out) != 2:
                rec["returned"] = type_name(out) + (f" of length {len(out)}" if isinstance(out, (tuple, list)) else "")
            else:
                rec["obs_chunks"], rec["act_chunks"] = _record(out[0]), _record(out[1])
            rec["inputs_unchanged"] = kept()
            data[name] = rec
    return data


def _bounds(lengths: list[int]) -> tuple[np.ndarray, np.ndarray]:
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    ends = np.cumsum(lengths).astype(np.int64) - 1
    episode = np.repeat(np.arange(len(lengths)), lengths)
    return starts[episode], ends[episode]


def _diagnose_rows(got: np.ndarray, ok: np.ndarray, ref: np.ndarray, lengths: list[int], what: str,
                   past: bool, call: str, layout_hint: str) -> None:
    """Explain how the rows a student took (got (N, steps), -1 = not an input row) differ from ref."""
    N, steps = ref.shape
    first, last = _bounds(lengths)
    t = np.arange(N)[:, None]
    offsets = np.arange(steps)[None, :]
    edge = "before the episode's first step" if past else "past the episode's last step"
    pad_with = "the episode's first observation" if past else "the episode's last action"
    padded = ref != ((t - (steps - 1) + offsets) if past else (t + offsets))  # where the reference pads
    inside = ~padded
    if not np.all(ok):
        zeros = ~ok
        if np.all(zeros <= padded) and zeros.any():
            fail(f"{call}: the {what} are padded with zeros {edge}", expected=f"{pad_with}, repeated",
                 got="zeros (or values that are not any input row)",
                 hint=f"clamp the index to the episode instead of filling with zeros: {pad_with} is repeated")
        fail(f"{call}: some {what} entries are not values of the input", expected="rows of the input, unchanged",
             got="other values (scaled, summed, zeros in the middle?)", hint=layout_hint)
    if np.array_equal(got, ref):  # the right rows, values a rounding away from the input's
        fail(f"{call}: the {what} are not exactly the input's values", expected="rows of the input, unchanged",
             got="values that differ from them by less than 1e-6", hint=layout_hint)
    if np.array_equal(got, ref[:, ::-1]) and steps > 1:
        fail(f"{call}: the {what} are in reverse order", expected="oldest first" if past else "the action at t first",
             got="newest first" if past else "the last action of the chunk first",
             hint="row t holds obs[t - To + 1], ..., obs[t] (oldest first)" if past else
             "row t holds act[t], act[t + 1], ..., act[t + Tp - 1]")
    unclamped = np.clip((t - (steps - 1) + offsets) if past else (t + offsets), 0, N - 1)
    if np.array_equal(got, unclamped) and not np.array_equal(ref, unclamped):
        fail(f"{call}: the {what} reach into the neighbouring episode at the episode boundaries",
             expected=f"{pad_with} repeated {edge}", got="rows of the previous episode" if past else
             "rows of the next episode", hint="clamp each step's indices to its own episode (from episode_starts), "
                                                "not to the whole dataset")
    if np.array_equal(got[inside], ref[inside]):
        # right inside the episodes, wrong where it pads: which end?
        fail(f"{call}: the {what} are right inside each episode but padded wrongly {edge}",
             expected=f"{pad_with} repeated", got=f"rows {got[padded][:6].tolist()} where the reference has "
                                                   f"{ref[padded][:6].tolist()}", hint=f"{edge} use {pad_with}")
    for shift in (-1, 1):
        inner = inside & (ref + shift >= first[:, None]) & (ref + shift <= last[:, None])
        if inner.any() and np.array_equal(got[inner], (ref + shift)[inner]):
            fail(f"{call}: the {what} are off by one step", expected="obs[t - To + 1], ..., obs[t]" if past else
                 "act[t], ..., act[t + Tp - 1]", got=("one step later" if shift > 0 else "one step earlier")
                 + " than that", hint="the history ends with the observation of step t itself" if past else
                 "the chunk starts with the action taken at step t itself")
    if np.all(got == got[:, :1]) and steps > 1 and not np.all(ref == ref[:, :1]):
        fail(f"{call}: every entry of a row holds the same step", expected=f"{steps} consecutive steps",
             got="one step repeated", hint="offset the index by 0, 1, ..., for each position of the row")
    bad = np.argwhere(got != ref)[0]
    fail(f"{call}: the {what} take the wrong steps (row {bad[0]}, position {bad[1]})",
         expected=f"step {ref[bad[0], bad[1]]}", got=f"step {got[bad[0], bad[1]]}", hint=layout_hint)


def judge_chunk_demos(data: dict[str, Any], expected: dict[str, Any] | None, hidden: bool = False) -> None:
    """Histories and chunks of every step, padded within their episode, laid out step-major."""
    require_expected(expected, "judge_chunk_demos")
    layout = ("row t is torch.cat([obs[t - To + 1], ..., obs[t]]) (oldest first), and the chunk "
              "torch.cat([act[t], ..., act[t + Tp - 1]]); indices clamped to the step's own episode")
    for name, rec in data.items():
        lengths, O, D, To, Tp = rec["lengths"], rec["O"], rec["D"], rec["To"], rec["Tp"]
        N = int(sum(lengths))
        call = (f"chunk_demos on {len(lengths)} episodes of lengths {lengths} (O={O}, D={D}, "
                f"obs_horizon={To}, pred_horizon={Tp})")
        if rec.get("error"):
            fail(f"{call} raised an error", expected=f"tensors of shapes ({N}, {To * O}) and ({N}, {Tp * D})",
                 got=rec["error"], hint=layout)
        if "returned" in rec:
            fail(f"{call} must return two tensors", expected="(obs_chunks, act_chunks)", got=rec["returned"],
                 hint="return obs_chunks, act_chunks")
        if not rec["inputs_unchanged"]:
            fail(f"{call} changed its inputs in place", expected="obs, act and episode_starts unchanged",
                 got="modified", hint="index into the inputs; do not write into them")
        for part, steps, dims, sign, what in (("obs_chunks", To, O, 1.0, "histories"),
                                              ("act_chunks", Tp, D, -1.0, "action chunks")):
            r = rec[part]
            want = (N, steps * dims)
            if r["type"] != "torch.Tensor":
                fail(f"{call}: the {what} must be a torch tensor", expected=f"torch.Tensor of shape {want}",
                     got=r["type"], hint="stay in torch (torch.stack, torch.cat, indexing)")
            shape = tuple(r["shape"])
            other = D if sign > 0 else O
            if shape != want and other != dims and shape == (N, steps * other):
                fail(f"{call}: the {what} hold the {'actions' if sign > 0 else 'observations'}",
                     expected=f"shape {want}, rows of {'obs' if sign > 0 else 'act'}", got=f"shape {shape}",
                     hint="the histories come from obs, the chunks from act")
            if shape != want:
                hint = layout
                if shape == (N, steps, dims):
                    hint = f"flatten each row: .reshape({N}, -1) gives ({N}, {steps * dims})"
                elif len(shape) == 2 and shape[0] < N:
                    hint = ("one pair per step of every episode, N in all: pad near the episode's edges instead "
                            "of skipping the steps whose history or chunk would not fit")
                elif len(shape) == 2 and shape[0] == N and shape[1] == dims:
                    hint = f"{steps} steps side by side, each of {dims} numbers"
                fail(f"{call}: the {what} have the wrong shape", expected=f"shape {want}", got=f"shape {shape}",
                     hint=hint)
            if not r["floating"]:
                fail(f"{call}: the {what} must be floating point", expected="float32", got="an integer tensor",
                     hint="index obs and act themselves; their dtype is float32")
            got_vals = np.asarray(r["values"], dtype=np.float64)
            ref_vals = np.asarray(expected[name][part]["values"], dtype=np.float64)
            if np.array_equal(got_vals, ref_vals):
                continue
            ref_rows, _ = decode(ref_vals, N, steps, dims, sign)
            got_rows, ok = decode(got_vals, N, steps, dims, sign)
            swapped = decode(got_vals, N, steps, dims, -sign)[1]
            if np.all(swapped) and not np.all(ok):
                fail(f"{call}: the {what} hold the {'actions' if sign > 0 else 'observations'}",
                     expected=f"rows of {'obs' if sign > 0 else 'act'}", got=f"rows of {'act' if sign > 0 else 'obs'}",
                     hint="the histories come from obs, the chunks from act")
            if dims > 1 and steps > 1:
                t_rows, t_ok = decode(got_vals, N, steps, dims, sign, dim_major=True)
                if np.all(t_ok) and np.all(t_rows == t_rows[:, :, :1]) and np.array_equal(t_rows[:, :, 0], ref_rows[:, :, 0]):
                    fail(f"{call}: the {what} are flattened dimension by dimension", expected="step by step: "
                         "[step 0 (all dims), step 1 (all dims), ...]", got="[dim 0 (all steps), dim 1 (all steps), ...]",
                         hint="index (N, steps, dims) and .reshape(N, -1) as it is; no transpose/permute before it")
            if np.all(ok) and not np.all(got_rows == got_rows[:, :, :1]):
                fail(f"{call}: the {what} mix the dimensions of different steps", expected="each step's "
                     f"{dims} numbers together", got="a scrambled layout", hint=layout)
            _diagnose_rows(got_rows[:, :, 0] if np.all(ok) else np.where(ok.all(-1), got_rows[:, :, 0], -1),
                           ok.all(-1), ref_rows[:, :, 0], lengths, what, sign > 0, call, layout)


# ====================================================================== receding_horizon_step

# case -> (B episodes, their start steps, n steps, To, Tp, Ta, O, D)
_STEP_CASES: dict[str, dict[str, tuple[int, tuple[int, ...], int, int, int, int, int, int]]] = {
    "visible": {"main": (3, (0, 0, 2), 11, 2, 6, 3, 2, 2), "whole_chunks": (2, (0, 1), 9, 1, 3, 3, 1, 2),
                "every_step": (2, (0, 3), 7, 3, 4, 1, 2, 1)},
    "hidden": {"main": (4, (0, 1, 1, 5), 14, 3, 5, 2, 2, 2), "whole_chunks": (3, (0, 2, 4), 12, 2, 4, 4, 1, 2),
               "every_step": (2, (0, 2), 8, 2, 2, 1, 3, 2), "one_obs": (3, (0, 0, 3), 10, 1, 6, 4, 2, 3)},
}
GARBAGE = 777.0
"""what the probe passes as history and plan of an episode that has not started (k = -1)"""


def obs_code(episode: int, t: int, dims: int) -> np.ndarray:
    """(dims,) the observation of ``episode`` at step ``t``: ``10000 (j + 1) + 100 episode + t``."""
    return 10000.0 * (np.arange(dims) + 1) + 100.0 * episode + t


class _Planner:
    """The probe's ``chunk_fn``: records each call's input; its chunk for a history encodes the history's
    newest observation (read at the step-major position of the newest step's first entry)."""

    def __init__(self, To: int, O: int, Tp: int, D: int) -> None:
        self.To, self.O, self.Tp, self.D = To, O, Tp, D
        self.calls: list[list[list[float]]] = []

    def __call__(self, x: Any) -> torch.Tensor:
        x = torch.as_tensor(x)
        self.calls.append(plain(x.detach().double()))
        if x.ndim != 2 or x.shape[1] != self.To * self.O:
            raise ValueError(f"chunk_fn expects histories of shape (n, {self.To * self.O}), got {tuple(x.shape)}")
        code = x[:, (self.To - 1) * self.O].double() - 10000.0  # 100 episode + t of the newest observation
        m = torch.arange(self.Tp, dtype=torch.float64)[None, :, None]
        d = torch.arange(self.D, dtype=torch.float64)[None, None, :]
        chunk = 10.0 * code[:, None, None] + m + 0.25 * d  # (n, Tp, D): the plan's step m, dimension d
        return chunk.reshape(len(x), -1).float()


def _drive(step_fn: Callable[..., Any], B: int, starts: tuple[int, ...], n_steps: int, To: int, Tp: int, Ta: int,
           O: int, D: int) -> dict[str, Any]:
    """Play B episodes (episode b live from step starts[b]) through ``step_fn`` as the kit's executor does."""
    planner = _Planner(To, O, Tp, D)
    state: dict[int, tuple[torch.Tensor, torch.Tensor, int]] = {}
    actions: list[list[Any]] = []
    calls_per_step: list[int] = []
    for s in range(n_steps):
        live = [b for b in range(B) if starts[b] <= s]
        obs = torch.tensor(np.stack([obs_code(b, s - starts[b], O) for b in live]), dtype=torch.float32)
        fresh = (torch.full((To, O), GARBAGE), torch.full((Tp, D), GARBAGE), -1)
        rows = [state.get(b, fresh) for b in live]
        history = torch.stack([h for h, _, _ in rows])
        plan = torch.stack([p for _, p, _ in rows])
        k = torch.tensor([c for _, _, c in rows], dtype=torch.long)
        before = len(planner.calls)
        out, err = call_student(step_fn, obs, history, plan, k, planner, Ta)
        calls_per_step.append(len(planner.calls) - before)
        if err is not None:
            return {"error": err, "at_step": s, "actions": actions, "calls_per_step": calls_per_step,
                    "calls": planner.calls[:40]}
        if not isinstance(out, (tuple, list)) or len(out) != 4:
            return {"returned": type_name(out) + (f" of length {len(out)}" if isinstance(out, (tuple, list)) else ""),
                    "at_step": s}
        action, history, plan, k = out
        rec = _record(action)
        if rec["type"] != "torch.Tensor" or tuple(rec["shape"]) != (len(live), D):
            return {"bad_action": rec, "at_step": s, "B": len(live), "actions": actions}
        # the state comes back in next step, stacked with new episodes' rows: it must keep its shapes
        bad = {}
        for part, value, want in (("history", history, (len(live), To, O)), ("plan", plan, (len(live), Tp, D)),
                                  ("k", k, (len(live),))):
            if part == "k" and not isinstance(value, torch.Tensor):  # the executor only reads int(k[row])
                try:
                    value = torch.as_tensor(value)
                except (TypeError, ValueError, RuntimeError):
                    pass
            shape = tuple(value.shape) if isinstance(value, torch.Tensor) else None
            if shape != want:
                bad[part] = {"got": type_name(value) if shape is None else f"shape {shape}", "want": list(want)}
        if bad:
            return {"bad_state": bad, "at_step": s, "B": len(live), "actions": actions}
        try:
            for row, b in enumerate(live):
                state[b] = (torch.as_tensor(history)[row].detach().clone(), torch.as_tensor(plan)[row].detach().clone(),
                            int(torch.as_tensor(k)[row]))
        except (IndexError, RuntimeError, TypeError, ValueError) as exc:
            return {"error": f"{type(exc).__name__}: the returned history, plan or k: {exc}"[:300], "at_step": s}
        actions.append([[b, *map(float, action[row].detach().double().tolist())] for row, b in enumerate(live)])
    return {"actions": actions, "calls_per_step": calls_per_step, "calls": planner.calls[:60],
            "n_calls": len(planner.calls), "rows_planned": int(sum(len(c) for c in planner.calls))}


def probe_receding_horizon_step(receding_horizon_step: Callable[..., Any], hidden: bool = False) -> dict[str, Any]:
    """Drives ``receding_horizon_step`` through the scripted batches of ``_STEP_CASES``."""
    data: dict[str, Any] = {}
    with isolated_rng(probe_seed(17)):
        for k, (name, case) in enumerate(_STEP_CASES["hidden" if hidden else "visible"].items()):
            B, starts, n_steps, To, Tp, Ta, O, D = case
            rng = np.random.default_rng(probe_seed(1700 + k + (50 if hidden else 0)))
            starts = tuple(int(v) for v in rng.permutation(np.asarray(starts)))
            rec = _drive(receding_horizon_step, B, starts, n_steps, To, Tp, Ta, O, D)
            rec.update(B=B, starts=list(starts), n_steps=n_steps, To=To, Tp=Tp, Ta=Ta, O=O, D=D)
            data[name] = rec
    return data


def _action_meaning(a: list[float], D: int) -> tuple[int, int, int] | None:
    """(episode, step t the plan was made at, position m in the plan) of a probe action, or None when the
    action is no entry of any chunk the probe's planner makes from a real observation."""
    v = np.asarray(a[1:], dtype=np.float64)
    base = v - 0.25 * np.arange(D)
    if not np.allclose(base, base[0], atol=1e-3) or abs(base[0] - round(base[0])) > 1e-3 or base[0] < 0:
        return None
    value = int(round(base[0]))
    m, code = value % 10, value // 10
    return code // 100, code % 100, m


def _calls_match(got: list, ref: list, To: int, O: int, how: str) -> bool:
    """Are the histories handed to chunk_fn the reference's laid out another way: ``how`` = "dim_major"
    (flattened dimension by dimension) or "newest_first"?"""
    if To < 2 or (how == "dim_major" and O < 2) or not got or not ref or len(got) != len(ref):
        return False
    if all(np.shape(g) == np.shape(r) and np.allclose(g, r) for g, r in zip(got, ref)):
        return False  # the same histories: nothing laid out differently
    for g, r in zip(got, ref):
        g, r = np.asarray(g), np.asarray(r)
        r3 = r.reshape(len(r), To, O)
        r3 = r3.transpose(0, 2, 1) if how == "dim_major" else r3[:, ::-1]
        if g.shape != r.shape or not np.allclose(_row_order(g), _row_order(r3.reshape(len(r), -1))):
            return False
    return True


def _row_order(rows: np.ndarray) -> np.ndarray:
    """The rows sorted lexicographically: the contract fixes which histories go to chunk_fn, not in which
    order the replanning episodes are stacked (each history names its episode, so no two rows are equal)."""
    rows = np.asarray(rows, dtype=np.float64)
    if rows.ndim != 2 or len(rows) < 2:
        return rows
    return rows[np.lexsort(rows.T[::-1])]


def _rows_by_step(calls: list, per_step: list[int]) -> list[list]:
    """The histories handed to chunk_fn at each step, its calls of the step one after another (the steps
    whose calls were all recorded)."""
    out, i = [], 0
    for n in per_step:
        if i + n > len(calls):
            break
        out.append([row for call in calls[i:i + n] for row in call])
        i += n
    return out


def judge_receding_horizon_step(data: dict[str, Any], expected: dict[str, Any] | None, hidden: bool = False) -> None:
    """The actions of the scripted batch equal the reference's: replan every Ta steps, from the updated history."""
    require_expected(expected, "judge_receding_horizon_step")
    rule = ("history <- [history[1:], obs] (obs repeated To times where k == -1); episodes with k == -1 or "
            "k >= action_horizon get a new plan from chunk_fn(history.reshape(n, -1)) and k = 0; "
            "action = plan[k]; k += 1")
    for name, rec in data.items():
        ref = expected[name]
        B, To, Tp, Ta, O, D = rec["B"], rec["To"], rec["Tp"], rec["Ta"], rec["O"], rec["D"]
        what = (f"receding_horizon_step on {B} episodes starting at steps {rec['starts']} "
                f"(obs_horizon={To}, pred_horizon={Tp}, action_horizon={Ta})")
        if "returned" in rec:
            fail(f"{what} must return four values", expected="(action, history, plan, k)", got=rec["returned"],
                 hint="return action, history, plan, k")
        if rec.get("error"):
            hint = rule
            if "chunk_fn expects histories" in rec["error"]:
                hint = (f"flatten the histories of the episodes that replan to (n, To * O) = (n, {To * O}): "
                        "history[replan].reshape(n, -1)")
            fail(f"{what} raised an error at step {rec['at_step']}", expected="one action per live episode",
                 got=rec["error"], hint=hint)
        if "bad_action" in rec:
            r = rec["bad_action"]
            fail(f"{what}: the action at step {rec['at_step']} has the wrong type or shape",
                 expected=f"torch.Tensor of shape ({rec['B']}, {D})",
                 got=f"{r['type']} of shape {tuple(r.get('shape', ()))}",
                 hint="one action per live episode: plan[torch.arange(B), k]")
        if "bad_state" in rec:
            part, r = next(iter(rec["bad_state"].items()))
            fail(f"{what}: the {part} returned at step {rec['at_step']} is not a tensor of the shape it came in",
                 expected=f"torch.Tensor of shape {tuple(r['want'])}", got=r["got"],
                 hint="return history (B, To, O), plan (B, Tp, D) and k (B,) as they were passed in; only "
                      "what goes to chunk_fn is flattened (history[replan].reshape(n, -1))")
        if rec["actions"] == ref["actions"]:
            continue
        if _calls_match(rec["calls"], ref["calls"], To, O, "newest_first"):
            fail(f"{what}: the histories are newest first", expected="oldest first: [obs[t-To+1], ..., obs[t]]",
                 got="newest first", hint="drop the oldest at the front and append obs at the end: "
                                          "torch.cat([history[:, 1:], obs[:, None]], dim=1)")
        if _calls_match(rec["calls"], ref["calls"], To, O, "dim_major"):
            fail(f"{what}: the histories handed to chunk_fn are flattened dimension by dimension",
                 expected="step by step, oldest first: [obs[t-To+1] (all dims), ..., obs[t] (all dims)]",
                 got="[dim 0 (all steps), dim 1 (all steps), ...]",
                 hint="history[replan].reshape(n, -1) as it is, with no transpose/permute, as chunk_demos lays them out")
        pairs = []  # (step of the episode, got meaning, wanted meaning) of every action
        for g_step, w_step in zip(rec["actions"], ref["actions"]):
            for g_a, w_a in zip(g_step, w_step):
                b = int(w_a[0])
                pairs.append((b, _action_meaning(g_a, D), _action_meaning(w_a, D)))
        known = [(b, g, w) for b, g, w in pairs if g is not None]
        if any(g is None for _, g, _ in pairs):
            b = next(b for b, g, _ in pairs if g is None)
            fail(f"{what}: episode {b} executes an action no chunk of its own holds",
                 expected="an action of a chunk that chunk_fn made from the updated history",
                 got="an action of a plan made from the rows passed in for a new episode (meaningless there)",
                 hint="on an episode's first step (k == -1) update the history (obs repeated To times) and plan "
                      "before executing anything; plan from the updated history")
        if any(g[0] != w[0] for _, g, w in known):
            fail(f"{what}: an episode executes another episode's plan", expected="each episode its own plan",
                 got="plans swapped between rows", hint="keep the rows in order: plan[torch.arange(B), k]")
        if all(g[2] == 0 for _, g, _ in known) and all(g[1] == 0 for _, g, _ in known):
            fail(f"{what}: each episode repeats the first action of its first plan", expected=f"a new action each step, "
                 f"a new plan every {Ta} steps", got="the counter k never advances",
                 hint="return k + 1: the executed action is counted")
        if all(g[2] == 0 for _, g, _ in known) and Ta > 1:
            fail(f"{what}: it plans a new chunk at every step", expected=f"a new plan every action_horizon = {Ta} steps",
                 got="a new plan at each step (only each chunk's first action runs)",
                 hint="replan only where k == -1 or k >= action_horizon")
        if all(g[2] == w[2] + 1 for _, g, w in known):
            fail(f"{what}: it skips each plan's first action", expected="plan[0] first", got="plan[1] first",
                 hint="a new plan starts at k = 0: execute plan[k], then count it (k + 1)")
        top = max(g[2] for _, g, _ in known)
        if top >= Ta:
            if top == Ta:
                fail(f"{what}: it executes {Ta + 1} actions of each chunk, one too many", expected=f"{Ta} (action_horizon)",
                     got=f"{Ta + 1}", hint="replan when k >= action_horizon (k counts the executed actions)")
            fail(f"{what}: it executes more of each chunk than action_horizon", expected=f"the first {Ta} of {Tp}",
                 got=f"up to action {top} of a chunk (counting from 0)",
                 hint="replan when k >= action_horizon, not when the plan runs out")
        later = [(g, w) for _, g, w in known if w[1] > 0]
        if later and all(g[1] == w[1] - 1 for g, w in later):
            fail(f"{what}: it plans from the history before the newest observation is shifted in",
                 expected="a plan from the history ending at the current step", got="one ending a step earlier",
                 hint="update the history with obs first, then call chunk_fn on it")
        wrong = next(((b, g, w) for b, g, w in known if g != w), None)
        if wrong is None:  # the right entries of the right plans, values a rounding away from the plan's
            fail(f"{what}: the actions are not exactly the plan's values", expected="plan[k] as chunk_fn returned it",
                 got="values that differ from it by less than 1e-3", hint="pick the action by indexing, without arithmetic")
        b, g, w = wrong
        fail(f"{what}: episode {b} executes the wrong action", expected=f"action {w[2]} of the plan made at its step {w[1]}",
             got=f"action {g[2]} of the plan made at its step {g[1]}", hint=rule)
    for name, rec in data.items():
        ref = expected[name]
        if rec["calls_per_step"] != ref["calls_per_step"]:
            if not all((c > 0) == (w > 0) for c, w in zip(rec["calls_per_step"], ref["calls_per_step"])):
                fail(f"receding_horizon_step ({name} case): chunk_fn is called at the wrong steps",
                     expected=f"calls per step {ref['calls_per_step']}", got=f"{rec['calls_per_step']}",
                     hint="call chunk_fn only when some episode replans, with the histories of those episodes")
            # else one call per replanning episode: slower, but the same plans from the same histories
        # the histories handed to the planner, step by step: a zero padding at an episode's start shows only here
        for g_rows, r_rows in zip(_rows_by_step(rec["calls"], rec["calls_per_step"]),
                                  _rows_by_step(ref["calls"], ref["calls_per_step"])):
            if not g_rows and not r_rows:
                continue
            # as a set of rows: the episodes that replan may be stacked in any order
            g, r = _row_order(np.asarray(g_rows, dtype=np.float64)), _row_order(np.asarray(r_rows, dtype=np.float64))
            if g.shape != r.shape:
                fail(f"receding_horizon_step ({name} case): chunk_fn gets the wrong number of histories",
                     expected=f"shape {r.shape}", got=f"shape {g.shape}",
                     hint="call it on the histories of the episodes that replan, and on no others")
            if not np.allclose(g, r):
                if np.any(np.isclose(g, 0.0)) and not np.any(np.isclose(r, 0.0)):
                    fail(f"receding_horizon_step ({name} case): a new episode's history is padded with zeros",
                         expected="its first observation repeated To times", got="zeros in the history",
                         hint="where k == -1: history = obs[:, None, :].expand(B, To, O)")
                if np.any(np.isclose(g, GARBAGE)):
                    fail(f"receding_horizon_step ({name} case): a new episode's history keeps what was passed in",
                         expected="its first observation repeated To times", got=f"the meaningless rows ({GARBAGE:g})",
                         hint="where k == -1, ignore the history passed in: obs repeated To times")
                if np.allclose(g, _row_order(r.reshape(len(r), rec["To"], rec["O"])[:, ::-1].reshape(len(r), -1))):
                    fail(f"receding_horizon_step ({name} case): the histories are newest first",
                         expected="oldest first", got="newest first",
                         hint="drop the oldest at the front and append obs at the end: torch.cat([history[:, 1:], obs[:, None]], 1)")
                fail(f"receding_horizon_step ({name} case): the histories handed to chunk_fn differ",
                     expected=f"{r[0].tolist()}", got=f"{g[0].tolist()}",
                     hint="oldest first, flattened step by step: history.reshape(n, -1)")


# ====================================================================== integration: replaying the expert

INTEGRATION: dict[str, Any] = {
    "style": "cw",
    "n_demos": 12,
    "chunk": (2, 8, 4),   # To, Tp, Ta
    "seed": 7,            # the demonstrations' collection seed (through probe_seed)
}
COVERAGE_GAP = 0.02      # |replayed max coverage - demonstrated max coverage|, per episode


class _Lookup(torch.nn.Module):
    """A chunk "policy" that returns, for each history, the chunk of the nearest demonstrated history."""

    def __init__(self, x: torch.Tensor, y: torch.Tensor, out_dim: int) -> None:
        super().__init__()
        self.x, self.y, self.out_dim = x.double(), y, out_dim

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        d = torch.cdist(h.double(), self.x)  # (n, N)
        return self.y[d.argmin(dim=1)]


def probe_chunk_integration(chunk_demos: Callable[..., Any], receding_horizon_step: Callable[..., Any],
                            hidden: bool = False) -> dict[str, Any]:
    """Chunks the expert's PushT demonstrations with ``chunk_demos``, replays them with a nearest-neighbour
    lookup through ``receding_horizon_step`` from the same start states, and compares the coverage."""
    import time

    from course_il.pusht_heads import ExpertAgent, make_env
    from course_il.policies.chunked import ChunkedAgent, chunk_dataset
    from course_il.rollout import episode_seed, rollout_batch

    cfg = INTEGRATION
    to, tp, ta = cfg["chunk"]
    t0 = time.perf_counter()
    with isolated_rng(probe_seed(cfg["seed"])):
        seed = probe_seed(cfg["seed"])
        demos = rollout_batch(make_env, ExpertAgent(cfg["style"]), [episode_seed(seed, i) for i in range(cfg["n_demos"])])
        data = chunk_dataset([(t.obs, t.act) for t in demos], to, tp, chunk_fn=chunk_demos)
        x, y = data.tensors()
        agent = ChunkedAgent(_Lookup(x, y, y.shape[1]), to, tp, ta, step_fn=receding_horizon_step, act_dim=2)
        replays = rollout_batch(make_env, agent, [t.seed for t in demos])
    return {
        "config": {k: list(v) if isinstance(v, tuple) else v for k, v in cfg.items()},
        "demo_max_coverage": [float(t.final_info["max_coverage"]) for t in demos],
        "replay_max_coverage": [float(t.final_info["max_coverage"]) for t in replays],
        "demo_success": [bool(t.success) for t in demos],
        "replay_success": [bool(t.success) for t in replays],
        "demo_lengths": [len(t) for t in demos],
        "replay_lengths": [len(t) for t in replays],
        "plans": agent.n_plans,
        "seconds": time.perf_counter() - t0,
    }


def judge_chunk_integration(data: dict[str, Any], expected: dict[str, Any] | None = None, hidden: bool = False) -> None:
    demo, replay = np.asarray(data["demo_max_coverage"]), np.asarray(data["replay_max_coverage"])
    gap = np.abs(replay - demo)
    to, tp, ta = data["config"]["chunk"]
    if np.all(gap <= COVERAGE_GAP) and sum(data["replay_success"]) >= sum(data["demo_success"]):
        return
    worst = int(np.argmax(gap))
    fail(f"replaying {len(demo)} expert demonstrations through your chunk_demos and receding_horizon_step "
         f"(To={to}, Tp={tp}, Ta={ta}) does not reproduce them: {int((gap > COVERAGE_GAP).sum())} replays drift off",
         expected=f"each replay's max coverage within {COVERAGE_GAP} of its demonstration's (success "
                  f"{sum(data['demo_success'])}/{len(demo)})",
         got=f"episode {worst}: {replay[worst]:.2f} against {demo[worst]:.2f} (success "
             f"{sum(data['replay_success'])}/{len(demo)})",
         hint="the unit checks above should pass first; a chunk that starts one step late, or a plan made from "
              "a stale history, makes every replay drift")


def warm() -> None:
    """The expected data and the stand-ins (``core.warm_checks``): the integration check collects nothing."""
    warm_checks(NOTEBOOK)


# ====================================================================== stand-ins
# Where the integration check's student function fails its own check, it runs with the reference solution's
# instead (autograder.core.install_stand_ins, from solutions/: the instructor's grading), so one mistake costs
# one exercise; without solutions/ it runs the student's own and says so.

USES: dict[str, tuple[str, ...]] = {"chunk_integration": ("chunk_demos", "receding_horizon_step")}
"""which earlier exercises each check may run with a stand-in for"""

# ====================================================================== registry

CHECKS: dict[str, Check] = {
    "chunk_demos": Check("chunk_demos", ("chunk_demos",), probe_chunk_demos, judge_chunk_demos, points=3),
    "receding_horizon_step": Check("receding_horizon_step", ("receding_horizon_step",), probe_receding_horizon_step,
                                   judge_receding_horizon_step, points=3),
    "chunk_integration": Check("chunk_integration", ("chunk_demos", "receding_horizon_step"), probe_chunk_integration,
                               judge_chunk_integration, cases=("visible",), uses_expected=False, points=2),
}
install_stand_ins(CHECKS, NOTEBOOK, USES)


# ====================================================================== the notebook's front ends

check_chunk_demos = front_end(CHECKS, "chunk_demos", NOTEBOOK,
    "Check ``chunk_demos(obs (N, O), act (N, D), episode_starts (E,), To, Tp) -> ((N, To*O), (N, Tp*D))``.")
check_receding_horizon_step = front_end(CHECKS, "receding_horizon_step", NOTEBOOK,
    "Check ``receding_horizon_step(obs, history, plan, k, chunk_fn, action_horizon) -> (action, history, plan, k)``.")
check_chunk_integration = front_end(CHECKS, "chunk_integration", NOTEBOOK,
    "Replay the expert's demonstrations through the student's two functions and require the same coverage.",
    report=lambda data: (f"{len(data['demo_max_coverage'])} demonstrations replayed, mean max coverage "
                         f"{np.mean(data['replay_max_coverage']):.2f} (demonstrated "
                         f"{np.mean(data['demo_max_coverage']):.2f}), {data['plans']} chunks planned, "
                         f"{data['seconds']:.1f} s"))
