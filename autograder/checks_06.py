"""Checks of notebook 06 (DAgger and expert intervention): ``dagger``, ``hg_dagger`` and their integration.

Each ``check_<name>(...)`` runs a probe (calls the student's function with the
check's own environment, expert, policy and ``fit_fn``, all instrumented, and
returns plain data: what was visited, who drove each step, which states were
labelled, what each ``fit_fn`` call was given, what came back) and a judge
(raises ``AssertionError`` with what was expected, what came back and a hint).

Nothing here runs the answer. The judges compare the student's dataset with the
log of the episodes the student's code played: the rows DAgger adds must be
exactly the states the rolled-out policy visited, labelled with the check
expert's action there; HG-DAgger's exactly the states where the expert drove.
Every learner step is logged with a checksum of the weights it acted with, and
every ``fit_fn`` call with the checksum it left: so the judges see whether the
retrained policy (not a copy made earlier) drives each round. The episodes'
reset seeds, who drove each step (beta strictly between 0 and 1 must mix the
drivers within episodes, step by step) and the episodes that failed (the
probes' learners and slips do fall into the lava) are judged round by round,
as is every entry of ``history``.

The integration check trains the kit's MLP classification policy with the
student's ``dagger`` on the lava corridor and requires a success rate.
"""

from __future__ import annotations

import math
import time
import zlib
from collections import Counter
from collections.abc import Callable
from typing import Any

import numpy as np

from autograder.core import (Check, close, fail, front_end, isolated_rng, plain, probe_seed, type_name)

NOTEBOOK = "06_dagger"

# ====================================================================== the instrumented world


class _Log:
    """One list of events, in the order they happened, shared by the env, the expert, the policy and fit_fn."""

    def __init__(self) -> None:
        self.events: list[tuple] = []

    def add(self, *event: Any) -> None:
        self.events.append(event)


def _cell_of(obs: Any, W: int) -> int:
    """The flat cell of a GridWorld observation (its one-hot part)."""
    o = np.asarray(obs, dtype=np.float32).reshape(-1)
    return int(np.argmax(o[2:]))


def _make_world(map_name: str, max_steps: int, slip: float, epsilon: float, log: _Log):
    import gymnasium as gym
    import torch

    from course_il.envs.gridworld import GridWorldEnv
    from course_il.experts.gridworld import GridWorldExpert
    from course_il.policies.discrete import TabularPolicy

    base = GridWorldEnv(map_name, slip=slip, max_steps=max_steps)
    W = base.shape[1]

    class Env(gym.Wrapper):
        def __init__(self) -> None:
            super().__init__(base)
            self._cell: int | None = None

        def reset(self, **kwargs: Any):
            obs, info = self.env.reset(**kwargs)
            self._cell = _cell_of(obs, W)
            log.add("reset", plain(kwargs.get("seed")))
            return obs, info

        def step(self, action: Any):
            obs, reward, terminated, truncated, info = self.env.step(action)
            log.add("step", self._cell, bool(terminated and not info["success"]), bool(terminated or truncated))
            self._cell = _cell_of(obs, W)
            return obs, reward, terminated, truncated, info

    class Expert:
        """The check's expert: GridWorld's "left" style, every call logged."""

        style = "left"

        def __init__(self) -> None:
            self.inner = GridWorldExpert(base, "left")

        def reset(self, seed: int | None = None) -> None:
            pass

        def act(self, obs: Any) -> int:
            log.add("expert_act", _cell_of(obs, W))
            return self.inner.act(np.asarray(obs, dtype=np.float32))

        def label(self, obs: Any) -> Any:
            o = np.asarray(obs, dtype=np.float32)
            cells = [_cell_of(x, W) for x in (o if o.ndim == 2 else o[None])]
            log.add("label", cells)
            return self.inner.label(o)

        def __getattr__(self, name: str) -> Any:
            return getattr(self.__dict__["inner"], name)

    class Policy(TabularPolicy):
        """The check's learner: a table (uniform where it has no data) with error rate epsilon; acting is logged."""

        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            if not torch.is_grad_enabled() or not self.training:
                log.add("policy_forward", int(obs.shape[0]), _fingerprint(self))
            return super().forward(obs)

        def act(self, obs: torch.Tensor, generator: torch.Generator | None = None, **kw: Any) -> torch.Tensor:
            log.add("policy_act", int(obs.shape[0]), _fingerprint(self))
            with torch.no_grad(), _quiet(log):
                return super().act(obs, generator=generator, **kw)

    policy = Policy(base.obs_dim)
    policy.epsilon = epsilon
    oracle = GridWorldExpert(base, "left")
    label_of = {i: int(oracle.label(base._obs_table[i])) for i in range(base.n_cells) if np.isfinite(oracle.dist[i])}

    def fit_fn(pol: Any, dataset: Any) -> list[float]:
        """The check's fit_fn: the table takes the majority label of each cell in the dataset (an exact fit)."""
        obs, act = np.asarray(dataset.obs), np.asarray(dataset.act).reshape(-1)
        cells = [_cell_of(o, W) for o in obs]
        log.add("fit", {"size": len(cells), "cells": cells, "acts": [int(a) for a in act],
                        "same_policy": pol is policy})
        votes: dict[int, Counter] = {}
        for c, a in zip(cells, act):
            votes.setdefault(c, Counter())[int(a)] += 1
        with torch.no_grad():
            policy.table.zero_()
            for c, v in votes.items():
                policy.table[c, v.most_common(1)[0][0]] = 10.0
        log.events[-1][1]["table"] = _fingerprint(policy)  # what the learner acts as after this fit
        return [0.0]

    return Env(), Expert(), policy, fit_fn, label_of, base


def _fingerprint(policy: Any) -> int:
    """A checksum of a tabular learner's weights: which fit_fn call (if any) it acts as."""
    return int(zlib.crc32(policy.table.detach().cpu().numpy().tobytes()))


class _quiet:
    """Inside the policy's own act, its forward call is not a separate decision."""

    def __init__(self, log: _Log) -> None:
        self.log = log

    def __enter__(self) -> None:
        self.n = len(self.log.events)

    def __exit__(self, *exc: object) -> None:
        del self.log.events[self.n:]


def _demos(base: Any, n: int, seed: int) -> Any:
    from course_il.data import Dataset
    from course_il.experts.gridworld import GridWorldExpert
    from course_il.rollout import rollout

    expert = GridWorldExpert(base, "left")
    trajs = [rollout(base, expert, probe_seed(seed + i)) for i in range(n)]
    return Dataset.from_trajectories(trajs, "course_il/GridWorld-v0")


def _summarise(log: _Log, W: int) -> dict[str, Any]:
    """The event log as rounds (the steps between fit calls, each with its driver), fits, label queries and
    episodes (one per env.reset, with its seed and steps, in order).

    Each step says who drove it and, when the learner did, whether the learner acted with the weights of the
    latest fit_fn call before it (``fresh``) or, if not, which fit's weights it had (``as_fit``: the first
    fit_fn call, counting from 0, that left those weights; None for none)."""
    fits, rounds, labels, episodes = [], [], [], []
    current: dict[str, Any] = {"steps": [], "episodes": 0, "failed": 0}
    decision: tuple[str, int | None] | None = None
    fired: bool | None = None  # hg_dagger: the last should_intervene answer before the step
    tables: list[int | None] = [None]  # the fingerprint after each fit; [0]: before any (filled at the first act)
    n_steps = 0
    for ev in log.events:
        kind = ev[0]
        if kind == "fit":
            fits.append({**ev[1], "after_steps": n_steps})
            tables.append(ev[1].get("table"))
            rounds.append(current)
            current = {"steps": [], "episodes": 0, "failed": 0}
        elif kind == "reset":
            current["episodes"] += 1
            episodes.append({"seed": ev[1], "steps": []})
        elif kind in ("expert_act", "policy_act", "policy_forward"):
            decision = ("expert", None) if kind == "expert_act" else ("learner", ev[2])
        elif kind == "rule":
            fired = ev[2]
        elif kind == "step":
            driver, table = decision or ("unknown", None)
            step: dict[str, Any] = {"cell": ev[1], "driver": driver, "failed": bool(ev[2]), "index": n_steps,
                                    "fired": fired}
            if driver == "learner":
                step["fresh"] = table == tables[-1] if len(tables) > 1 else True
                matches = [i for i, t in enumerate(tables[1:]) if t == table]
                step["as_fit"] = matches[0] if matches else None  # the earliest fit with those weights
            current["steps"].append(step)
            if episodes:
                episodes[-1]["steps"].append(step)
            n_steps += 1
            decision, fired = None, None
            if ev[2]:
                current["failed"] += 1
        elif kind == "label":
            labels.extend(ev[1])
    rounds.append(current)
    # rounds[0] is before the first fit (it should be empty: BC first); rounds[k] follows fit k
    return {"fits": fits, "segments": rounds, "label_cells": labels, "episodes": episodes}


def _result_data(result: Any, policy: Any, W: int) -> dict[str, Any]:
    def get(name: str) -> Any:
        if isinstance(result, dict):
            return result.get(name, _MISSING)
        return getattr(result, name, _MISSING)

    out: dict[str, Any] = {"type": type_name(result)}
    missing = [n for n in ("policy", "dataset", "n_expert_labels", "history") if get(n) is _MISSING]
    out["missing"] = missing
    if missing:
        return out
    out["policy_is_given"] = get("policy") is policy
    ds = get("dataset")
    try:
        obs, act = np.asarray(ds.obs), np.asarray(ds.act).reshape(-1)
        out["dataset"] = {"size": int(len(obs)), "cells": [_cell_of(o, W) for o in obs], "acts": [int(a) for a in act]}
    except Exception as exc:  # noqa: BLE001 - any non-dataset is reported, not raised
        out["dataset"] = {"error": f"{type(exc).__name__}: {exc}"}
    try:
        out["n_expert_labels"] = int(get("n_expert_labels"))
    except (TypeError, ValueError):
        out["n_expert_labels"] = None
    hist = get("history")
    try:
        out["history"] = plain([dict(h) for h in hist])
    except (TypeError, ValueError):
        out["history"] = None
    return out


_MISSING = object()

# ====================================================================== dagger

_DAGGER_CASES = {
    "visible": {"map": "lava_corridor", "max_steps": 40, "slip": 0.0, "epsilon": 0.3, "n_demos": 2,
                "betas": [0.7, 0.3, 0.0], "episodes_per_round": 3, "seed": 3},
    "hidden": {"map": "cliff", "max_steps": 14, "slip": 0.1, "epsilon": 0.2, "n_demos": 3,
               "betas": [1.0, 0.6, 0.4, 0.0], "episodes_per_round": 3, "seed": 11},
}


def probe_dagger(dagger: Callable[..., Any], hidden: bool = False) -> dict[str, Any]:
    """Runs ``dagger`` with the check's instrumented GridWorld, expert, tabular learner and fit_fn."""
    cfg = _DAGGER_CASES["hidden" if hidden else "visible"]
    log = _Log()
    env, expert, policy, fit_fn, label_of, base = _make_world(cfg["map"], cfg["max_steps"], cfg["slip"],
                                                              cfg["epsilon"], log)
    demos = _demos(base, cfg["n_demos"], 1000 + cfg["seed"])
    W = base.shape[1]
    betas = list(cfg["betas"])
    seed = probe_seed(cfg["seed"])
    result = dagger(env, expert, policy, fit_fn, demos, len(betas), cfg["episodes_per_round"],
                    lambda i: betas[int(i)], seed)
    summary = _summarise(log, W)
    return {"config": plain(cfg), "seed": seed, "demos": {"size": len(demos), "cells": [_cell_of(o, W) for o in demos.obs],
                                            "acts": [int(a) for a in demos.act]},
            "label_of": {str(k): v for k, v in label_of.items()}, **summary, "result": _result_data(result, policy, W)}


def _multiset(xs: list) -> Counter:
    return Counter(tuple(x) if isinstance(x, list) else x for x in xs)


def _judge_common(data: dict[str, Any], name: str, n_rounds: int) -> tuple[dict, list]:
    res = data["result"]
    if res.get("missing"):
        fail(f"{name} must return a result with policy, dataset, n_expert_labels and history",
             expected="course_il.interactive.InteractiveResult(policy, dataset, n_expert_labels, history)",
             got=f"{res['type']} without {', '.join(res['missing'])}",
             hint="return InteractiveResult(policy, dataset, n_labels, history)")
    if not res["policy_is_given"]:
        fail(f"{name} must train the policy it is given and return it", expected="result.policy is policy",
             got="another object", hint="train the policy in place with fit_fn(policy, dataset); do not build a new one")
    if "error" in res["dataset"]:
        fail(f"{name} must return the aggregated dataset (a course_il.data.Dataset)", expected="a Dataset",
             got=res["dataset"]["error"], hint="aggregate with dataset = dataset.concat(new_data)")
    fits = data["fits"]
    if any(not f["same_policy"] for f in fits):
        fail(f"{name} called fit_fn with another policy", expected="fit_fn(policy, dataset)", got="a different object",
             hint="retrain the policy you were given")
    return res, fits


def _judge_demos_kept(name: str, data: dict[str, Any], res: dict[str, Any], n_new: int) -> None:
    demo = list(zip(data["demos"]["cells"], data["demos"]["acts"]))
    ds = list(zip(res["dataset"]["cells"], res["dataset"]["acts"]))
    first_fit = data["fits"][0] if data["fits"] else None
    if (ds[:len(demo)] != demo or (first_fit is not None and first_fit["size"] < len(demo))
            or (n_new > 0 and len(ds) == n_new)):
        fail(f"{name} dropped the demonstrations: the returned dataset does not start with the {len(demo)} "
             "demonstrated state-action pairs", expected="the demonstrations first, then everything labelled since",
             got=f"{res['dataset']['size']} rows, {sum(a == b for a, b in zip(ds, demo))} of the first {len(demo)} "
                 "equal to the demonstrations",
             hint="start from dataset = demos and only ever add to it (dataset = dataset.concat(new)); train on "
                  "the demonstrations first")


def _judge_rows(name: str, data: dict[str, Any], res: dict[str, Any], want_cells: list[int], what: str) -> None:
    label_of = {int(k): v for k, v in data["label_of"].items()}
    added_cells = res["dataset"]["cells"][len(data["demos"]["cells"]):]
    added_acts = res["dataset"]["acts"][len(data["demos"]["cells"]):]
    wrong = [(c, a) for c, a in zip(added_cells, added_acts) if label_of.get(c) != a]
    if _multiset(added_cells) != _multiset(want_cells):
        extra = sum((_multiset(added_cells) - _multiset(want_cells)).values())
        short = sum((_multiset(want_cells) - _multiset(added_cells)).values())
        fail(f"{name} must add exactly {what} to the dataset (after the demonstrations)",
             expected=f"{len(want_cells)} new rows, one per such state",
             got=f"{len(added_cells)} new rows ({extra} not among them, {short} of them missing)",
             hint=("label every state of the rolled-out episodes (traj.obs) and aggregate them all, round after "
                   "round: dataset = dataset.concat(new); not the demonstrations' states, and not only the last round"
                   if name == "dagger" else
                   "label only the states where the expert drove (drive(...).expert_drove) and add those"))
    if wrong:
        fail(f"{name} labelled {len(wrong)} of {len(added_acts)} new states with something other than the expert's "
             "action there", expected="expert.label(obs) for every new state",
             got=f"e.g. action {wrong[0][1]} where the expert says {label_of.get(wrong[0][0])}",
             hint="the actions in the trajectory are what the learner did; the labels must be the expert's: "
                  "expert.label(obs)")



def _rounds_of(data: dict[str, Any], n_rounds: int, per_round: int) -> list[list[dict[str, Any]]]:
    """The episodes (one per env.reset, in order) of each round: round i holds episodes i * per_round ...;
    rounds with too few episodes are short (the episode counts are judged separately)."""
    eps = data["episodes"]
    return [eps[i * per_round:(i + 1) * per_round] for i in range(n_rounds)]


def _judge_seeds(name: str, data: dict[str, Any], n_rounds: int, per_round: int) -> None:
    """Episode j of round i starts from env.reset(seed=episode_seed(seed, i * per_round + j))."""
    from course_il.rollout import episode_seed

    got = [ep["seed"] for ep in data["episodes"]]
    want = [episode_seed(int(data["seed"]), n) for n in range(n_rounds * per_round)]
    if got == want:
        return
    n = next((i for i, (g, w) in enumerate(zip(got, want)) if g != w), min(len(got), len(want)))
    i, j = divmod(n, per_round)
    repeats = len(got) == len(want) and all(g == want[k % per_round] for k, g in enumerate(got))
    fail(f"{name}'s episodes start from the wrong seeds: episode {j} of round {i} was reset with seed "
         f"{got[n] if n < len(got) else 'none'}" + (" (every round replays the first round's episodes)" if repeats else ""),
         expected=f"episode_seed(seed, i * episodes_per_round + j) = episode_seed({data['seed']}, {n}) = "
                  f"{want[n] if n < len(want) else 'no further episode'}",
         got=f"seeds {got[:max(n + 1, 3)]}{' ...' if len(got) > max(n + 1, 3) else ''}",
         hint="drive(env, policy, expert, seed=episode_seed(seed, i * episodes_per_round + j), ...): each episode "
              "of each round has its own seed, counted over all rounds")


def _judge_retrains(name: str, data: dict[str, Any], rounds: list[list[dict[str, Any]]], labelled: Callable) -> None:
    """After every round that added labels, fit_fn is called on the aggregated dataset (with them) before the
    next round's first step: the next round is driven by the retrained learner."""
    fits = data["fits"]
    for i, eps in enumerate(rounds):
        steps = [st for ep in eps for st in ep["steps"]]
        n_new = sum(1 for st in steps if labelled(st))
        if not steps or not n_new:
            continue
        last = steps[-1]["index"]
        later = [st["index"] for ep_list in rounds[i + 1:] for ep in ep_list for st in ep["steps"]]
        nxt = later[0] if later else math.inf
        between = [f for f in fits if last < f["after_steps"] <= nxt]
        if not between:
            fail(f"{name} must retrain the policy after every round: round {i} added {n_new} labels, but "
                 + (f"round {i + 1} was rolled out" if later else "it returned") + " without a fit_fn call in between",
                 expected=f"fit_fn(policy, dataset) after round {i}'s rollouts"
                          + (f" and before round {i + 1}'s" if later else ""),
                 got="fit_fn calls (dataset size, after how many env steps): "
                     f"{[(f['size'], f['after_steps']) for f in fits]}; round {i} ended after step {last + 1}",
                 hint="aggregate, then fit_fn(policy, dataset) inside the loop, every round: retraining once at "
                      "the end leaves every later round to a learner that never saw the earlier rounds' labels")


def _judge_fresh_learner(name: str, rounds: list[list[dict[str, Any]]]) -> None:
    """Every learner step is taken with the weights of the latest fit_fn call before it."""
    for i, eps in enumerate(rounds):
        stale = [st for ep in eps for st in ep["steps"] if st["driver"] == "learner" and not st.get("fresh", True)]
        if stale:
            as_fit = stale[0].get("as_fit")
            what = ("the behavior-cloned policy (after the first fit_fn call, on the demonstrations)" if as_fit == 0
                    else f"the policy after fit_fn call {as_fit}" if as_fit is not None
                    else "weights that no fit_fn call left in the policy")
            fail(f"the learner that drives {name}'s round {i} is not the retrained policy: {len(stale)} of its steps "
                 f"were taken by a learner with the weights of {what}",
                 expected="the policy passed to fit_fn, as the latest fit_fn call left it",
                 got=f"a learner acting as {what} (a frozen copy?)",
                 hint="drive(env, policy, ...) with the very policy you retrain with fit_fn(policy, dataset), not a "
                      "copy made before: round i is rolled out with the newest learner")


def _judge_history_rounds(name: str, hist: list, want: list[dict[str, float]], explain: dict[str, str]) -> None:
    """history[i][key] == want[i][key] for every round and key."""
    for i, (h, w) in enumerate(zip(hist, want)):
        if not isinstance(h, dict):
            fail(f"{name}'s history[{i}] must be a dict", expected="{'round': i, ...}", got=type(h).__name__,
                 hint="history.append({...}) once per round")
        for key, value in w.items():
            got = h.get(key)
            ok = isinstance(got, (int, float)) and not isinstance(got, bool) and close(got, value, rtol=1e-6, atol=1e-9)
            if not ok:
                fail(f"{name}'s history[{i}][{key!r}] is wrong ({explain[key]})", expected=value, got=got,
                     hint="one dict per round i in range(n_rounds), with that round's own numbers: round = i (from "
                          "0); dataset_size = len(dataset) after aggregating round i; n_unsafe = episodes of "
                          "round i that failed (Drive.failed)")


def _judge_beta_mixture(rounds: list[list[dict[str, Any]]], betas: list[float]) -> None:
    """0 < beta < 1: the expert drives each step with probability beta, independently (not a coin per episode)."""
    # all the episodes of all such rounds with one driver each: improbable for a mixture per step (short episodes
    # make a single round weak evidence; the rounds together are strong)
    mixed = [(beta, [ep for ep in eps if ep["steps"]]) for beta, eps in zip(betas, rounds) if 0.0 < beta < 1.0]
    singles = [len({st["driver"] for st in ep["steps"]}) == 1 for _, eps in mixed for ep in eps]
    p_all = math.prod(beta ** len(ep["steps"]) + (1 - beta) ** len(ep["steps"]) for beta, eps in mixed for ep in eps)
    drivers = {st["driver"] for _, eps in mixed for ep in eps for st in ep["steps"]}
    if singles and all(singles) and len(drivers) == 2 and p_all < 1e-4:
        fail(f"with beta strictly between 0 and 1 (rounds {[i for i, b in enumerate(betas) if 0 < b < 1]}) the expert "
             f"must drive each step with probability beta, but each of the {len(singles)} episodes had one driver "
             "throughout: a coin per episode instead of a mixture per step",
             expected="the expert and the learner alternating within each episode, step by step",
             got=f"{sum(1 for _, eps in mixed for ep in eps if ep['steps'][0]['driver'] == 'expert')} episodes by the "
                 "expert alone, the others by the learner alone",
             hint="drive(env, policy, expert, seed, beta=beta) draws who drives at every step; pass it "
                  "beta_schedule(i) itself, and do not draw once per episode who drives it")
    for i, (beta, eps) in enumerate(zip(betas, rounds)):
        if not 0.0 < beta < 1.0:
            continue
        lengths = [len(ep["steps"]) for ep in eps if ep["steps"]]
        drivers = [{st["driver"] for st in ep["steps"]} for ep in eps if ep["steps"]]
        p_single = math.prod(beta ** n + (1 - beta) ** n for n in lengths)  # all one driver, by chance
        singles = sorted({next(iter(d)) for d in drivers if len(d) == 1})
        if lengths and all(len(d) == 1 for d in drivers) and p_single < 1e-4:
            who = (f"the expert drove every step of all {len(lengths)} episodes: the expert is rolled out regardless "
                   "of beta, or a coin per episode chose it each time" if singles == ["expert"] else
                   f"the learner drove every step of all {len(lengths)} episodes: the learner drives regardless of "
                   "beta, or a coin per episode chose it each time" if singles == ["learner"] else
                   f"each of the {len(lengths)} episodes had one driver throughout: a coin per episode instead of a "
                   "mixture per step")
            fail(f"with beta = {beta:g} (round {i}) the expert must drive each step with probability beta, but {who}",
                 expected="the expert and the learner alternating within each episode, step by step",
                 got=f"episodes driven by {[next(iter(d)) for d in drivers]} alone (lengths {lengths})",
                 hint="drive(env, policy, expert, seed, beta=beta) draws who drives at every step; pass it "
                      "beta_schedule(i) itself, and do not draw once per episode who drives it")
        n = sum(lengths)
        k = sum(st["driver"] == "expert" for ep in eps for st in ep["steps"])
        if n and abs(k - n * beta) > 4.5 * math.sqrt(n * beta * (1 - beta)) + 1:
            why = (": the expert is rolled out regardless of beta" if k == n else
                   ": the learner drives regardless of beta" if k == 0 else "")
            fail(f"with beta = {beta:g} (round {i}) the expert should drive about {beta:.0%} of the steps, but drove "
                 f"{k} of {n} ({k / n:.0%}){why}", expected=f"the expert with probability beta = {beta:g} per step",
                 got=f"{k / n:.0%} of the steps",
                 hint="pass beta=beta_schedule(i) itself to drive(...): beta is the probability that the EXPERT "
                      "drives (not 1 - beta, not a fixed number)")


def judge_dagger(data: dict[str, Any], expected: dict[str, Any] | None = None, hidden: bool = False) -> None:
    """Verdict on ``probe_dagger`` data (no reference data needed: the log says what was visited)."""
    cfg = data["config"]
    n_rounds = len(cfg["betas"])
    res, fits = _judge_common(data, "dagger", n_rounds)
    segments = data["segments"][1:]  # after each fit
    rounds = segments[:n_rounds]
    if len(fits) < n_rounds:
        fail(f"dagger must retrain the policy after every round: fit_fn was called {len(fits)} times in "
             f"{n_rounds} rounds", expected=f"at least {n_rounds} calls of fit_fn(policy, dataset)",
             got=f"{len(fits)} calls", hint="after aggregating each round's labels, call fit_fn(policy, dataset)")
    visited_per_round = [[s["cell"] for s in r["steps"]] for r in rounds]
    if data["segments"][0]["steps"] and fits:
        fail("dagger rolled out the policy before training it on the demonstrations", expected="fit_fn on the demos first",
             got=f"{len(data['segments'][0]['steps'])} steps before the first fit_fn",
             hint="start with behavior cloning: fit_fn(policy, demos), then the rounds")
    _judge_beta_mixture(_rounds_of(data, n_rounds, cfg["episodes_per_round"]), cfg["betas"])
    # beta: 1 -> only the expert drives, 0 -> only the learner
    for i, (beta, r) in enumerate(zip(cfg["betas"], rounds)):
        drivers = Counter(s["driver"] for s in r["steps"])
        if not r["steps"]:
            fail(f"dagger played no episode in round {i}", expected=f"{cfg['episodes_per_round']} episodes per round",
                 got="none", hint="each round: roll out episodes_per_round episodes of the beta-mixture")
        if beta == 1.0 and drivers.get("learner", 0):
            fail(f"with beta = 1 (round {i}) only the expert may drive, but the learner chose {drivers['learner']} of "
                 f"{len(r['steps'])} actions", expected="beta_i = beta_schedule(i) honoured: the expert with probability beta",
                 got=f"drivers {dict(drivers)}", hint="pass beta=beta_schedule(i) to drive(...)")
        if beta == 0.0 and drivers.get("expert", 0):
            fail(f"with beta = 0 (round {i}) only the learner may drive, but the expert chose {drivers['expert']} of "
                 f"{len(r['steps'])} actions: the expert is rolled out regardless of beta",
                 expected="the learner drives every step", got=f"drivers {dict(drivers)}",
                 hint="the rollouts use the mixture beta_i * expert + (1 - beta_i) * learner with beta_i = "
                      "beta_schedule(i): drive(env, policy, expert, seed, beta=beta_schedule(i))")
        if r["episodes"] != cfg["episodes_per_round"]:
            fail(f"dagger must roll out episodes_per_round={cfg['episodes_per_round']} episodes per round; round {i} "
                 f"had {r['episodes']}", expected=cfg["episodes_per_round"], got=r["episodes"],
                 hint="for j in range(episodes_per_round): drive(...)")
    per_round = cfg["episodes_per_round"]
    _judge_seeds("dagger", data, n_rounds, per_round)
    by_episode = _rounds_of(data, n_rounds, per_round)
    _judge_retrains("dagger", data, by_episode, lambda st: True)
    _judge_fresh_learner("dagger", by_episode)
    # the dataset keeps the demonstrations and grows every round
    _judge_demos_kept("dagger", data, res, sum(len(v) for v in visited_per_round))
    sizes = [f["size"] for f in fits]
    if any(b <= a for a, b in zip(sizes, sizes[1:])):
        fail("the dataset dagger trains on must grow every round (aggregation), but it did not",
             expected="D <- D ∪ D_i: every fit_fn call sees more data than the one before",
             got=f"dataset sizes at the fit_fn calls: {sizes}",
             hint="dataset = dataset.concat(new_data), not dataset = new_data")
    if fits and fits[-1]["size"] != res["dataset"]["size"]:
        fail("the dataset dagger returns is not the one it last trained on", expected=fits[-1]["size"],
             got=res["dataset"]["size"], hint="return the aggregated dataset the final fit_fn call was given")
    all_visited = [c for v in visited_per_round for c in v]
    _judge_rows("dagger", data, res, all_visited, "the states the rolled-out policy visited")
    if res["n_expert_labels"] != len(all_visited):
        fail("dagger's n_expert_labels must count the states the expert labelled in the rounds",
             expected=len(all_visited), got=res["n_expert_labels"],
             hint="add the number of states labelled each round (the demonstrations are not counted)")
    hist = res["history"]
    if not isinstance(hist, list) or len(hist) != n_rounds:
        fail("dagger's history must have one dict per round", expected=f"{n_rounds} dicts",
             got=f"{type(hist).__name__} of length {len(hist) if isinstance(hist, list) else '?'}",
             hint="history.append({'round': i, 'beta': beta, 'n_labels': ..., 'dataset_size': ..., 'n_unsafe': ...})")
    want, size = [], data["demos"]["size"]
    for i, eps in enumerate(by_episode):
        n = sum(len(ep["steps"]) for ep in eps)
        size += n
        want.append({"round": i, "beta": cfg["betas"][i], "n_labels": n, "dataset_size": size,
                     "n_unsafe": sum(any(st["failed"] for st in ep["steps"]) for ep in eps)})
    _judge_history_rounds("dagger", hist, want, {
        "round": "the round's number i, from 0", "beta": "beta_schedule(i)",
        "n_labels": "the states labelled in this round", "dataset_size": "len(dataset) after aggregating this round",
        "n_unsafe": "the episodes of this round that failed (Drive.failed)"})


# ====================================================================== hg_dagger

_HG_CASES = {
    "visible": {"map": "lava_corridor", "max_steps": 40, "slip": 0.0, "epsilon": 0.3, "n_demos": 2, "n_rounds": 2,
                "episodes_per_round": 3, "seed": 5},
    "hidden": {"map": "lava_corridor", "max_steps": 30, "slip": 0.2, "epsilon": 0.25, "n_demos": 1, "n_rounds": 3,
               "episodes_per_round": 2, "seed": 13},
}


def _off_corridor_rule(log: _Log, W: int, never: bool) -> Callable[[Any, dict], bool]:
    def should_intervene(obs: Any, info: dict) -> bool:
        # in the first three cells (a two-step segment at every start), or off the expert's row in two columns
        # of three: the expert drives; in the third the learner is left alone on the shoulder, next to the lava
        row, col = info["cell"]
        fires = (not never) and (col <= 2 or (row != 1 and col % 3 != 0))
        log.add("rule", _cell_of(obs, W), fires)
        return fires

    return should_intervene


def _probe_hg_once(hg_dagger: Callable[..., Any], cfg: dict[str, Any], never: bool) -> dict[str, Any]:
    log = _Log()
    env, expert, policy, fit_fn, label_of, base = _make_world(cfg["map"], cfg["max_steps"], cfg["slip"],
                                                              cfg["epsilon"], log)
    W = base.shape[1]
    demos = _demos(base, cfg["n_demos"], 2000 + cfg["seed"])
    rule = _off_corridor_rule(log, W, never)
    seed = probe_seed(cfg["seed"])
    result = hg_dagger(env, expert, policy, fit_fn, demos, cfg["n_rounds"], cfg["episodes_per_round"], rule, seed)
    summary = _summarise(log, W)
    episodes = summary["episodes"]
    steps = [st for ep in episodes for st in ep["steps"]]
    interventions = sum(_interventions(ep["steps"]) for ep in episodes)
    return {"config": plain(cfg), "seed": seed, "demos": {"size": len(demos), "cells": [_cell_of(o, W) for o in demos.obs],
                                                          "acts": [int(a) for a in demos.act]},
            "label_of": {str(k): v for k, v in label_of.items()}, "steps": steps,
            "n_rule_calls": sum(ev[0] == "rule" for ev in log.events), "interventions": interventions,
            "failed_episodes": sum(any(st["failed"] for st in ep["steps"]) for ep in episodes),
            "fits": summary["fits"], "segments": summary["segments"], "episodes": episodes,
            "result": _result_data(result, policy, W)}


def _interventions(steps: list[dict[str, Any]]) -> int:
    """Runs of expert-driven steps in one episode (Drive.n_interventions)."""
    drove = [st["driver"] == "expert" for st in steps]
    return int(bool(drove and drove[0])) + sum(int(b and not a) for a, b in zip(drove, drove[1:]))


def probe_hg_dagger(hg_dagger: Callable[..., Any], hidden: bool = False) -> dict[str, Any]:
    """Runs ``hg_dagger`` with the check's instrumented world, once with a rule that fires off the corridor's
    row and once with a rule that never fires."""
    cfg = _HG_CASES["hidden" if hidden else "visible"]
    return {"main": _probe_hg_once(hg_dagger, cfg, never=False), "never": _probe_hg_once(hg_dagger, cfg, never=True)}


def judge_hg_dagger(data: dict[str, Any], expected: dict[str, Any] | None = None, hidden: bool = False) -> None:
    """Verdict on ``probe_hg_dagger`` data."""
    main = data["main"]
    cfg = main["config"]
    res, fits = _judge_common(main, "hg_dagger", cfg["n_rounds"])
    steps = main["steps"]
    if not steps:
        fail("hg_dagger played no episode", expected=f"{cfg['n_rounds']} rounds of {cfg['episodes_per_round']} episodes",
             got="no env.step", hint="each round: drive(env, policy, expert, seed, should_intervene=should_intervene)")
    if main["n_rule_calls"] < len(steps):
        fail("hg_dagger must ask should_intervene(obs, info) at every step", expected=f"{len(steps)} calls",
             got=f"{main['n_rule_calls']} calls", hint="pass should_intervene to drive(...); it is asked before each action")
    bad = [s for s in steps if (s["driver"] == "expert") != bool(s["fired"])]
    if bad:
        s = bad[0]
        fail("in hg_dagger the expert must drive exactly when should_intervene fires, and the learner otherwise",
             expected="expert when should_intervene(obs, info) is True, else the learner",
             got=f"{len(bad)} steps otherwise (e.g. the {s['driver']} drove where should_intervene said {s['fired']})",
             hint="drive(env, policy, expert, seed, should_intervene=should_intervene): beta stays 0")
    if main["segments"][0]["steps"]:
        fail("hg_dagger rolled out the policy before training it on the demonstrations",
             expected="fit_fn(policy, demos) first", got=f"{len(main['segments'][0]['steps'])} steps before the first "
                                                         "fit_fn call", hint="start with behavior cloning: "
                                                                             "fit_fn(policy, demos), then the rounds")
    n_rounds, per_round = cfg["n_rounds"], cfg["episodes_per_round"]
    if len(main["episodes"]) != n_rounds * per_round:
        fail(f"hg_dagger must roll out episodes_per_round={per_round} episodes in each of its {n_rounds} rounds",
             expected=f"{n_rounds * per_round} episodes", got=f"{len(main['episodes'])}",
             hint="for j in range(episodes_per_round): drive(...), in every round")
    _judge_seeds("hg_dagger", main, n_rounds, per_round)
    expert_cells = [s["cell"] for s in steps if s["driver"] == "expert"]
    _judge_demos_kept("hg_dagger", main, res, len(expert_cells))
    _judge_rows("hg_dagger", main, res, expert_cells, "the states where the expert drove (the intervention segments)")
    by_episode = _rounds_of(main, n_rounds, per_round)
    _judge_retrains("hg_dagger", main, by_episode, lambda st: st["driver"] == "expert")
    _judge_fresh_learner("hg_dagger", by_episode)
    if res["n_expert_labels"] != len(expert_cells):
        fail("hg_dagger's n_expert_labels must count the states the expert labelled (its intervention steps)",
             expected=len(expert_cells), got=res["n_expert_labels"],
             hint="add the number of expert-driven states of each round")
    hist = res["history"]
    if not isinstance(hist, list) or len(hist) != cfg["n_rounds"]:
        fail("hg_dagger's history must have one dict per round", expected=f"{cfg['n_rounds']} dicts",
             got=f"{type(hist).__name__}", hint="history.append({... 'n_interventions': ..., 'n_unsafe': ...})")
    _judge_history_rounds("hg_dagger", hist, _hg_history(main, by_episode), _HG_HISTORY)
    if fits and fits[-1]["size"] != res["dataset"]["size"]:
        fail("the dataset hg_dagger returns is not the one it last trained on", expected=fits[-1]["size"],
             got=res["dataset"]["size"], hint="retrain with fit_fn(policy, dataset) after aggregating")
    never = data["never"]
    nres = never["result"]
    if nres.get("missing") or "error" in nres.get("dataset", {}):
        _judge_common(never, "hg_dagger", cfg["n_rounds"])
    if nres["dataset"]["size"] != never["demos"]["size"] or nres["n_expert_labels"] != 0:
        fail("with a should_intervene that never fires, hg_dagger must add no labels: the expert never drove",
             expected=f"the demonstrations only ({never['demos']['size']} rows), n_expert_labels 0",
             got=f"{nres['dataset']['size']} rows, n_expert_labels {nres['n_expert_labels']}",
             hint="HG-DAgger labels only the intervention segments, not every visited state as DAgger does")
    hist = nres["history"]
    if not isinstance(hist, list) or len(hist) != cfg["n_rounds"]:
        fail("hg_dagger's history must have one dict per round, also when should_intervene never fires",
             expected=f"{cfg['n_rounds']} dicts", got=f"{type(hist).__name__}",
             hint="history.append({...}) in every round, with n_labels 0 where nothing was labelled")
    _judge_history_rounds("hg_dagger (with a should_intervene that never fires)", hist,
                          _hg_history(never, _rounds_of(never, n_rounds, per_round)), _HG_HISTORY)


_HG_HISTORY = {"round": "the round's number i, from 0", "n_labels": "the expert-driven states of this round",
               "dataset_size": "len(dataset) after aggregating this round",
               "n_interventions": "the times control passed to the expert this round: Drive.n_interventions counts "
                                  "each run of expert steps once",
               "n_unsafe": "the episodes of this round that failed (Drive.failed)"}


def _hg_history(run: dict[str, Any], rounds: list[list[dict[str, Any]]]) -> list[dict[str, float]]:
    """What history[i] must say, from the log of the episodes of each round."""
    want, size = [], run["demos"]["size"]
    for i, eps in enumerate(rounds):
        n = sum(st["driver"] == "expert" for ep in eps for st in ep["steps"])
        size += n
        want.append({"round": i, "n_labels": n, "dataset_size": size,
                     "n_interventions": sum(_interventions(ep["steps"]) for ep in eps),
                     "n_unsafe": sum(any(st["failed"] for st in ep["steps"]) for ep in eps)})
    return want


# ====================================================================== integration

INTEGRATION = {
    "map": "lava_corridor",
    "epsilon": 0.02,        # the learner's error rate
    "n_demos": 2,           # expert episodes (all the same: the corridor)
    "n_rounds": 3,
    "episodes_per_round": 8,
    "round_steps": 200,     # gradient steps per fit_fn call (cross-entropy, the kit's train_loop)
    "hidden": 64,
    "n_eval": 100,
    "seed": 0,
    "eval_seed": 900_000,
}
SUCCESS_MIN = 0.9  # success of the DAgger-trained learner (behavior cloning alone: about 80 %)


def probe_dagger_integration(dagger: Callable[..., Any], hidden: bool = False) -> dict[str, Any]:
    """Trains the kit's MLP classification policy with the student's ``dagger`` (beta = 0) on the lava corridor
    and evaluates it, and behavior cloning alone for comparison."""
    import gymnasium as gym

    from course_il.envs.gridworld import GridWorldEnv
    from course_il.experts.gridworld import GridWorldExpert
    from course_il.interactive import constant_beta, expert_demos, make_fit
    from course_il.policies.discrete import CellTableAgent, make_discrete_policy
    from course_il.rollout import episode_seed, rollout

    cfg = INTEGRATION
    t0 = time.perf_counter()
    with isolated_rng(cfg["seed"]):  # as every integration probe: the instructor's salt moves torch's seed too
        env = gym.make("course_il/GridWorld-v0", map_name=cfg["map"])
        expert = GridWorldExpert(env.unwrapped, "left")
        demos = expert_demos(env, expert, cfg["n_demos"], seed=cfg["seed"])
        obs_dim = demos.obs.shape[1]
        rates = {}
        for name in ("bc", "dagger"):
            policy = make_discrete_policy("mlp", obs_dim, hidden=cfg["hidden"], seed=cfg["seed"], epsilon=cfg["epsilon"])
            fit_fn = make_fit(n_steps=cfg["round_steps"], seed=cfg["seed"])
            n_labels = 0
            if name == "bc":
                fit_fn(policy, demos)
            else:
                result = dagger(env, expert, policy, fit_fn, demos, cfg["n_rounds"], cfg["episodes_per_round"],
                                constant_beta(0.0), cfg["seed"])
                n_labels = int(getattr(result, "n_expert_labels", 0))
            agent = CellTableAgent.from_policy(policy, env.unwrapped)
            wins = sum(rollout(env, agent, episode_seed(probe_seed(cfg["eval_seed"]), i)).success for i in range(cfg["n_eval"]))
            rates[name] = {"successes": int(wins), "episodes": cfg["n_eval"], "n_labels": n_labels}
    return {"config": dict(cfg), **rates, "seconds": time.perf_counter() - t0}


def judge_dagger_integration(data: dict[str, Any], expected: dict[str, Any] | None = None, hidden: bool = False) -> None:
    cfg, d, bc = data["config"], data["dagger"], data["bc"]
    rate = d["successes"] / d["episodes"]
    if rate < SUCCESS_MIN:
        fail(f"the learner trained with your dagger reaches the goal in {d['successes']} of {d['episodes']} seeded "
             f"episodes ({rate:.0%}); the threshold is {SUCCESS_MIN:.0%} (behavior cloning alone: "
             f"{bc['successes'] / bc['episodes']:.0%})", expected=f"success >= {SUCCESS_MIN:.0%}", got=f"{rate:.0%}",
             hint="the unit checks above should pass first; the reference passes with this budget "
                  f"({cfg['n_rounds']} rounds of {cfg['episodes_per_round']} episodes)")


# ====================================================================== registry

CHECKS: dict[str, Check] = {
    "dagger": Check("dagger", ("dagger",), probe_dagger, judge_dagger, uses_expected=False, points=5),
    "hg_dagger": Check("hg_dagger", ("hg_dagger",), probe_hg_dagger, judge_hg_dagger, uses_expected=False, points=4),
    "dagger_integration": Check("dagger_integration", ("dagger",), probe_dagger_integration, judge_dagger_integration,
                                cases=("visible",), uses_expected=False, points=3),
}


# ====================================================================== the notebook's front ends

check_dagger = front_end(CHECKS, "dagger", NOTEBOOK,
    "Check a student's ``dagger(env, expert, policy, fit_fn, demos, n_rounds, episodes_per_round, beta_schedule, "
    "seed)``.")
check_hg_dagger = front_end(CHECKS, "hg_dagger", NOTEBOOK,
    "Check a student's ``hg_dagger(env, expert, policy, fit_fn, demos, n_rounds, episodes_per_round, "
    "should_intervene, seed)``.")
check_dagger_integration = front_end(CHECKS, "dagger_integration", NOTEBOOK,
    "Train with the student's ``dagger`` on the lava corridor and require the success threshold.",
    report=lambda data: (f"success {data['dagger']['successes'] / data['dagger']['episodes']:.0%} with DAgger "
                         f"({data['dagger']['n_labels']} expert labels) vs "
                         f"{data['bc']['successes'] / data['bc']['episodes']:.0%} with behavior cloning alone "
                         f"(threshold {SUCCESS_MIN:.0%}), {data['seconds']:.1f} s"))
