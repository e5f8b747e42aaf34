"""Checks of notebook 05 (covariate shift): ``state_visitation`` and ``expected_mistakes``.

Each ``check_<name>(...)`` runs a probe (calls the student's function on inputs
chosen here and returns plain data) and a judge (raises ``AssertionError`` with
what was expected, what came back and a hint); see ``autograder.core``.

Nothing here computes the answers. ``state_visitation`` is compared with the
reference data in ``autograder/expected/05_covariate_shift.json`` and with
properties of inputs built for the purpose (a final position no action was
taken in, two trajectories of different lengths in disjoint cells, a revisited
cell, a non-square map). ``expected_mistakes`` is run with the check's own
policies whose mistake counts are known by construction (the expert itself: 0;
a learner that is always wrong: the horizon; a scripted walk into the lava; a
single mistake before the goal; a mistake after the horizon), with an
instrumented environment that records the seeds and steps, and on a seeded
stochastic learner against the reference value.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from autograder.core import (Check, allclose, close, fail, front_end, plain, probe_seed, require_expected, type_name)

NOTEBOOK = "05_covariate_shift"

# ====================================================================== state_visitation

# A case: the map shape and trajectories as lists of (row, col) cells, the positions
# after reset and after each step (so T actions give T + 1 cells). The last cell of
# each trajectory is one no action was taken in.
_VISIT_CASES: dict[str, dict[str, Any]] = {
    "visible": {
        "shape": (3, 5),
        # revisits (0, 1) in the first; final cells (2, 4), (0, 4), (2, 0) never visited before
        "main": [[(0, 0), (0, 1), (1, 1), (0, 1), (2, 4)],
                 [(1, 3), (1, 2), (0, 4)],
                 [(1, 0), (1, 1), (1, 2), (1, 3), (1, 4), (2, 3), (2, 0)]],
        "one_step": [[(2, 3), (1, 3)]],
        # disjoint cells, 1 and 3 actions: pooled 1/4 and 3/4, averaged per trajectory 1/2 and 1/2
        "lengths": [[(0, 0), (0, 1)], [(2, 2), (2, 3), (2, 4), (1, 4)]],
        # cells with col < H, so that swapping row and column stays inside the map
        "swap": [[(0, 1), (0, 2), (1, 2), (2, 2)], [(2, 0), (2, 1), (1, 0)]],
        "gridworld": {"map": "four_rooms", "slip": 0.2, "n": 4, "seed": 5},
    },
    "hidden": {
        "shape": (4, 7),
        "main": [[(3, 6), (3, 5), (2, 5), (3, 5), (3, 4), (0, 0)],
                 [(0, 2), (1, 2), (1, 3), (1, 2), (1, 1), (1, 2), (2, 6)],
                 [(2, 2), (2, 3), (0, 6)]],
        "one_step": [[(2, 1), (0, 5)]],
        "lengths": [[(0, 0), (0, 1), (0, 2)], [(3, 3), (3, 4), (3, 5), (3, 6), (2, 6), (1, 6)]],
        "swap": [[(0, 1), (1, 1), (2, 1), (3, 1), (3, 2)], [(3, 0), (2, 0)]],
        "gridworld": {"map": "pillar", "slip": 0.25, "n": 3, "seed": 9},
    },
}


def _synthetic_trajectories(cells_list: list[list[tuple[int, int]]], shape: tuple[int, int]) -> list[Any]:
    """Trajectories of a GridWorld-like map of ``shape`` through the given cells (obs as GridWorld encodes them)."""
    from course_il.rollout import Trajectory

    H, W = shape
    out = []
    for k, cells in enumerate(cells_list):
        cells = np.asarray(cells, dtype=np.int64)  # (T + 1, 2)
        obs = np.zeros((len(cells), 2 + H * W), dtype=np.float32)
        obs[:, 0] = 2.0 * (cells[:, 0] + 0.5) / H - 1.0
        obs[:, 1] = 2.0 * (cells[:, 1] + 0.5) / W - 1.0
        obs[np.arange(len(cells)), 2 + cells[:, 0] * W + cells[:, 1]] = 1.0
        T = len(cells) - 1
        out.append(Trajectory(obs=obs[:-1].copy(), act=np.ones(T, dtype=np.int64), reward=np.full(T, -0.01),
                              agent_pos=np.stack([cells[:, 1] + 0.5, cells[:, 0] + 0.5], axis=1).astype(np.float64),
                              success=False, end_reason="time_limit", mode="none", seed=k, final_obs=obs[-1].copy(),
                              truncated=True))
    return out


def _visit_record(state_visitation: Callable[..., Any], trajectories: list[Any], shape: tuple[int, int]) -> dict[str, Any]:
    try:
        out = state_visitation(trajectories, shape)
    except IndexError as exc:  # typically rows and columns swapped on a non-square map: judged with a hint
        return {"type": None, "shape": None, "values": None, "error": f"IndexError: {exc}", "inputs_unchanged": True}
    rec: dict[str, Any] = {"type": type_name(out)}
    try:
        arr = np.asarray(out.detach().cpu().numpy() if hasattr(out, "detach") else out, dtype=np.float64)
    except (TypeError, ValueError):
        rec.update(shape=None, values=None)
        return rec
    rec.update(shape=list(arr.shape), values=plain(arr) if arr.size <= 4096 else None,
               finite=bool(np.all(np.isfinite(arr))), sum=float(arr.sum()) if arr.size else None)
    rec["inputs_unchanged"] = True
    return rec


def probe_state_visitation(state_visitation: Callable[..., Any], hidden: bool = False) -> dict[str, Any]:
    """Calls ``state_visitation`` on the synthetic cases of ``_VISIT_CASES`` and on seeded GridWorld rollouts."""
    case = _VISIT_CASES["hidden" if hidden else "visible"]
    shape = tuple(case["shape"])
    data: dict[str, Any] = {"shape": list(shape)}
    for name in ("main", "one_step", "lengths", "swap"):
        trajs = _synthetic_trajectories(case[name], shape)
        before = [t.agent_pos.copy() for t in trajs]
        rec = _visit_record(state_visitation, trajs, shape)
        rec["inputs_unchanged"] = all(np.array_equal(b, t.agent_pos) for b, t in zip(before, trajs))
        rec["cells"] = [[list(c) for c in cells] for cells in case[name]]
        data[name] = rec
    g = case["gridworld"]
    from course_il.envs.gridworld import GridWorldEnv
    from course_il.experts.gridworld import GridWorldExpert
    from course_il.rollout import rollout

    env = GridWorldEnv(g["map"], slip=g["slip"])
    expert = GridWorldExpert(env, "left")
    trajs = [rollout(env, expert, probe_seed(g["seed"] + i)) for i in range(g["n"])]
    rec = _visit_record(state_visitation, trajs, env.shape)
    rec["n_states"] = int(sum(len(t) for t in trajs))
    data["gridworld"] = rec
    return data


def _grid(rec: dict[str, Any]) -> np.ndarray:
    return np.asarray(rec["values"], dtype=np.float64)


def _judge_visit_case(name: str, rec: dict[str, Any], exp: dict[str, Any], shape: tuple[int, int]) -> None:
    H, W = shape
    if rec.get("error"):
        fail(f"state_visitation raised an error on a map of H={H} rows and W={W} columns ({name} case)",
             expected="an array of shape (H, W)", got=rec["error"],
             hint="index the counts [row, col] with shape (H, W): the row is floor(agent_pos[:, 1]) (y), the column "
                  "floor(agent_pos[:, 0]) (x); with rows and columns swapped, or a position rounded up instead of "
                  "floored, the index runs off the map")
    if rec.get("values") is None or rec.get("shape") is None:
        fail(f"state_visitation must return an array of shape (H, W) = {shape} ({name} case)",
             expected="a numpy array of floats", got=rec["type"],
             hint="start from counts = np.zeros(shape) and return counts / counts.sum()")
    if tuple(rec["shape"]) != shape:
        hint = "one entry per cell of the map: np.zeros(shape) with shape = (H, W)"
        if tuple(rec["shape"]) == (W, H):
            hint = "rows first: the array is indexed [row, col] with shape (H, W); agent_pos is (x, y) = (col + 0.5, row + 0.5)"
        fail(f"state_visitation returned the wrong shape for a map of H={H} rows and W={W} columns ({name} case)",
             expected=f"shape {shape}", got=f"shape {tuple(rec['shape'])}", hint=hint)
    if not rec["finite"] or np.any(_grid(rec) < 0):
        fail(f"state_visitation returned negative or non-finite values ({name} case)", expected="a distribution over cells",
             got=str(np.round(_grid(rec), 4).tolist()), hint="count visits (>= 0) and divide by the total")
    if not rec["inputs_unchanged"]:
        fail("state_visitation changed the trajectories it was given", expected="traj.agent_pos unchanged",
             got="modified", hint="read the positions; do not write into them (no in-place floor or -=)")
    got, ref = _grid(rec), np.asarray(exp["values"], dtype=np.float64)
    if allclose(got, ref, rtol=1e-7, atol=1e-10):  # expected data keep 9 digits
        return
    n_states = sum(len(c) - 1 for c in rec.get("cells", [])) or rec.get("n_states")
    total = float(got.sum())
    if not close(total, 1.0, rtol=0, atol=1e-6):
        hint = "divide the counts by their total, so the entries sum to 1"
        if n_states and close(total, float(n_states), rtol=0, atol=1e-6):
            hint = "these are visit counts: divide by the total number of visits so the distribution sums to 1"
        fail(f"the visitation distribution must sum to 1 ({name} case)", expected=1.0, got=total, hint=hint)
    cells = rec.get("cells")
    support = [(r, c) for r in range(H) for c in range(W) if ref[r, c] > 0]
    if support and all(c < H and r < W for r, c in support) and all(
            close(got[c, r], ref[r, c], rtol=1e-6, atol=1e-9) for r, c in support):
        fail("state_visitation has rows and columns swapped: the mass is at [col, row] instead of [row, col] "
             f"({name} case)", expected="counts[row, col]", got="counts[col, row]",
             hint="agent_pos is (x, y) = (col + 0.5, row + 0.5): the row is floor(agent_pos[:, 1]), "
                  "the column floor(agent_pos[:, 0])")
    if cells:
        anywhere = {tuple(x) for c in cells for x in c}
        stray = [(r, c) for r in range(H) for c in range(W) if got[r, c] > 1e-12 and (r, c) not in anywhere]
        if stray:
            fail(f"state_visitation puts mass on cell (row {stray[0][0]}, col {stray[0][1]}), where no trajectory "
                 f"ever was ({name} case)", expected="mass only on the visited cells",
                 got=f"mass {got[stray[0]]:.4g} there",
                 hint="positions are cell centres (col + 0.5, row + 0.5): np.floor them to the cell's index "
                      "(np.round rounds 0.5 to 0 but 1.5 to 2)")
        finals = {tuple(c[-1]) for c in cells}
        visited = {tuple(x) for c in cells for x in c[:-1]}
        only_final = [f for f in finals if f not in visited]
        if any(got[r, c] > 1e-12 for r, c in only_final):
            fail(f"state_visitation gives mass to the final position of a trajectory ({name} case)",
                 expected="only the states in which an action was taken: agent_pos[:-1] (as many as traj.obs)",
                 got=f"mass {max(got[r, c] for r, c in only_final):.4g} at a cell that is only ever a last position",
                 hint="agent_pos has T + 1 rows (after reset and after each step); the last one is where the "
                      "episode ended, no action was taken there: use traj.agent_pos[:-1]")
        if name == "lengths":
            first = {tuple(x) for x in cells[0][:-1]}
            mass_first = float(sum(got[r, c] for r, c in first))
            if close(mass_first, 0.5, rtol=0, atol=1e-6):
                fail("state_visitation averages per trajectory instead of pooling every visit (lengths case)",
                     expected=f"mass {len(cells[0]) - 1}/{n_states} on the first, shorter trajectory's cells",
                     got=f"{mass_first:.4g}", hint="add up the visits of all trajectories first, then normalise "
                                                   "once: every visited state counts the same")
        if name == "main":
            # cells that one trajectory visits twice, and cells visited once in all
            rev = [x for x in visited if any(sum(tuple(y) == x for y in c[:-1]) > 1 for c in cells)]
            single = [x for x in visited if sum(tuple(y) == x for c in cells for y in c[:-1]) == 1]
            if rev and single and all(close(got[r, c], got[single[0]], rtol=0, atol=1e-9) for r, c in rev):
                fail("state_visitation counts a cell once per trajectory although the trajectory was there twice (main case)",
                     expected="every visit counts", got="each cell once",
                     hint="np.add.at(counts, (rows, cols), 1) adds repeated indices; counts[rows, cols] += 1 does not")
    k = int(np.argmax(np.abs(got - ref)))
    r, c = divmod(k, W)
    fail(f"state_visitation gives the wrong distribution ({name} case)",
         expected=f"{ref[r, c]:.6g} at cell (row {r}, col {c})", got=f"{got[r, c]:.6g}",
         hint="cells from floor(agent_pos[:-1]) (x is the column, y the row), counted over all trajectories, "
              "divided by the total number of visits")


def judge_state_visitation(data: dict[str, Any], expected: dict[str, Any] | None, hidden: bool = False) -> None:
    """Verdict on ``probe_state_visitation`` data; ``expected`` is the same probe's data for the reference."""
    require_expected(expected, "judge_state_visitation")
    shape = tuple(data["shape"])
    for name in ("one_step", "lengths", "main", "swap"):
        _judge_visit_case(name, data[name], expected[name], shape)
    g, eg = data["gridworld"], expected["gridworld"]
    _judge_visit_case("GridWorld rollouts", g, eg, tuple(eg["shape"]))


# ====================================================================== expected_mistakes


def _recording_env(map_name: str, agent: Any, max_steps: int = 500, slip: float = 0.0, expert: Any = None) -> Any:
    """A GridWorld (a gym.Wrapper) that records its reset seeds, the steps of each episode, whether each
    step's action is the one ``agent`` returned last and, per episode, whether each action was ``expert``'s
    label of the state it was taken in and whether the episode ended in a failure (with ``slip`` a move the
    expert chose can slip into the lava)."""
    import gymnasium as gym

    from course_il.envs.gridworld import GridWorldEnv

    class Recorder(gym.Wrapper):
        def __init__(self) -> None:
            super().__init__(GridWorldEnv(map_name, max_steps=max_steps, slip=slip))
            self.reset_seeds: list[Any] = []
            self.steps: list[int] = []
            self.took_learner: list[bool] = []
            self.episodes: list[dict[str, Any]] = []  # per episode: "matched" per step, "failed"
            self._obs: Any = None

        def reset(self, **kwargs: Any):
            self.reset_seeds.append(plain(kwargs.get("seed")))
            self.steps.append(0)
            self.episodes.append({"matched": [], "failed": False})
            obs, info = self.env.reset(**kwargs)
            self._obs = obs
            return obs, info

        def step(self, action: Any):
            if self.steps:
                self.steps[-1] += 1
            try:
                a = int(np.asarray(action).reshape(()))
            except (TypeError, ValueError):
                a = None
            self.took_learner.append(a is not None and a == agent.last)
            if expert is not None and self.episodes and self._obs is not None:
                self.episodes[-1]["matched"].append(a is not None and a == int(expert.label(self._obs)))
            obs, reward, terminated, truncated, info = self.env.step(action)
            self._obs = obs
            if self.episodes and terminated and not info["success"]:
                self.episodes[-1]["failed"] = True
            return obs, reward, terminated, truncated, info

    return Recorder()


class _Agent:
    """The check's learner: ``act(obs)`` from a rule of (obs, step, expert label, rng); records its resets and actions."""

    def __init__(self, expert: Any, rule: str, eps: float = 0.0, script: dict[int, int] | None = None) -> None:
        self.expert, self.rule, self.eps, self.script = expert, rule, eps, script or {}
        self.reset_seeds: list[Any] = []
        self.actions: list[list[int]] = []
        self.rng = np.random.default_rng(probe_seed(987_654))  # used if the policy is never reset
        self.t = 0
        self.last: int | None = None

    def reset(self, seed: int | None = None) -> None:
        self.reset_seeds.append(plain(seed))
        self.rng = np.random.default_rng(seed)
        self.actions.append([])
        self.t = 0

    def act(self, obs: np.ndarray) -> int:
        label = int(self.expert.label(obs))
        if self.rule == "expert":
            a = label
        elif self.rule == "opposite":
            a = (label + 2) % 4
        elif self.rule == "script":
            a = self.script.get(self.t, label)
        else:  # "eps": the expert's label, a uniformly random action with probability eps
            a = int(self.rng.integers(4)) if self.rng.random() < self.eps else label
        if not self.actions:
            self.actions.append([])
        self.actions[-1].append(a)
        self.t += 1
        self.last = a
        return a


# case -> map, learner rule, horizon, n_episodes, seed (and the value known by construction, if any)
UP, RIGHT, DOWN, LEFT = 0, 1, 2, 3
_MISTAKE_CASES: dict[str, dict[str, dict[str, Any]]] = {
    "visible": {
        "expert": {"map": "lava_corridor", "rule": "expert", "horizon": 30, "n": 3, "seed": 0, "known": 0.0},
        # left of the start is the wall: it stays there, wrong at every step
        "always_wrong": {"map": "lava_corridor", "rule": "opposite", "horizon": 12, "n": 3, "seed": 1, "known": 12.0},
        "horizon_one": {"map": "lava_corridor", "rule": "eps", "eps": 0.5, "horizon": 1, "n": 40, "seed": 2},
        # down onto the shoulder (mistake), down into the lava (mistake): 2 steps, then 8 more in the lava
        "lava": {"map": "lava_corridor", "rule": "script", "script": {0: DOWN, 1: DOWN}, "horizon": 10, "n": 2,
                 "seed": 3, "known": 10.0},
        # one bump into the pillar room's wall, then the expert: 13 steps to the goal, far inside the horizon
        "goal": {"map": "pillar", "rule": "script", "script": {0: DOWN}, "horizon": 40, "n": 2, "seed": 4,
                 "known": 1.0},
        # the only mistake comes at step 5, after a horizon of 4
        "beyond_horizon": {"map": "lava_corridor", "rule": "script", "script": {5: UP}, "horizon": 4, "n": 2,
                           "seed": 5, "known": 0.0},
        "stochastic": {"map": "lava_corridor", "rule": "eps", "eps": 0.15, "horizon": 40, "n": 30, "seed": 7},
        # the expert itself on the slippery cliff: a move along the lava that slips into it is no mistake of the
        # learner's, so a failed episode counts only its remaining steps, not its fatal one
        "slips": {"map": "cliff", "rule": "expert", "slip": 0.2, "horizon": 20, "n": 6, "seed": 8},
    },
    "hidden": {
        "expert": {"map": "four_rooms", "rule": "expert", "horizon": 25, "n": 2, "seed": 10, "known": 0.0},
        "always_wrong": {"map": "cliff", "rule": "opposite", "horizon": 17, "n": 4, "seed": 11, "known": 17.0},
        "horizon_one": {"map": "pillar", "rule": "eps", "eps": 0.6, "horizon": 1, "n": 50, "seed": 12},
        "lava": {"map": "lava_corridor", "rule": "script", "script": {2: DOWN, 3: DOWN}, "horizon": 9, "n": 3,
                 "seed": 13, "known": 7.0},
        "goal": {"map": "four_rooms", "rule": "script", "script": {1: UP}, "horizon": 60, "n": 2, "seed": 14,
                 "known": 1.0},
        "beyond_horizon": {"map": "pillar", "rule": "script", "script": {6: DOWN}, "horizon": 6, "n": 2, "seed": 15,
                           "known": 0.0},
        "stochastic": {"map": "lava_corridor", "rule": "eps", "eps": 0.2, "horizon": 33, "n": 25, "seed": 17},
        "slips": {"map": "cliff", "rule": "eps", "eps": 0.1, "slip": 0.25, "horizon": 24, "n": 8, "seed": 18},
    },
}


def _probe_mistakes_once(expected_mistakes: Callable[..., Any], cfg: dict[str, Any]) -> dict[str, Any]:
    from course_il.experts.gridworld import GridWorldExpert

    from course_il.envs.gridworld import GridWorldEnv

    expert = GridWorldExpert(GridWorldEnv(cfg["map"]), "left")
    agent = _Agent(expert, cfg["rule"], cfg.get("eps", 0.0), cfg.get("script"))
    env = _recording_env(cfg["map"], agent, max_steps=500, slip=cfg.get("slip", 0.0), expert=expert)
    out = expected_mistakes(env, agent, expert, cfg["horizon"], cfg["n"], probe_seed(cfg["seed"]))
    rec: dict[str, Any] = {"type": type_name(out), "horizon": cfg["horizon"], "n": cfg["n"], "seed": probe_seed(cfg["seed"]),
                           "known": cfg.get("known"), "slip": cfg.get("slip", 0.0)}
    try:
        rec["value"] = float(out)
    except (TypeError, ValueError):
        rec["value"] = None
    rec["env_reset_seeds"] = env.reset_seeds
    rec["agent_reset_seeds"] = agent.reset_seeds
    rec["steps"] = env.steps
    rec["env_took_learner_actions"] = bool(env.took_learner) and all(env.took_learner)
    rec["n_learner_calls"] = int(sum(len(ep) for ep in agent.actions))
    if cfg.get("slip"):
        rec["episodes"] = env.episodes
    return rec


def probe_expected_mistakes(expected_mistakes: Callable[..., Any], hidden: bool = False) -> dict[str, Any]:
    """Runs ``expected_mistakes`` on every case of ``_MISTAKE_CASES`` with the check's env, expert and learners."""
    cases = _MISTAKE_CASES["hidden" if hidden else "visible"]
    return {name: _probe_mistakes_once(expected_mistakes, cfg) for name, cfg in cases.items()}


_SPEC = ("for each episode i: env.reset(seed=seed + i), policy.reset(seed + i); then up to `horizon` steps of the "
         "policy's action, one mistake where it differs from expert.label(obs); a failure (lava) counts every "
         "remaining step of the horizon; return the mean over the episodes")


def judge_expected_mistakes(data: dict[str, Any], expected: dict[str, Any] | None, hidden: bool = False) -> None:
    """Verdict on ``probe_expected_mistakes`` data; ``expected`` is the same probe's data for the reference."""
    require_expected(expected, "judge_expected_mistakes")
    for name, rec in data.items():
        if rec["value"] is None:
            fail(f"expected_mistakes must return a number (the mean number of mistakes), {name} case",
                 expected="a Python float", got=rec["type"], hint="return total_mistakes / n_episodes")
    n, seed = data["always_wrong"]["n"], data["always_wrong"]["seed"]
    # 1. episodes and seeds
    for name, rec in data.items():
        want = [rec["seed"] + i for i in range(rec["n"])]
        if rec["env_reset_seeds"] != want:
            fail(f"expected_mistakes must play n_episodes={rec['n']} episodes, episode i from env.reset(seed=seed + i) "
                 f"({name} case, seed={rec['seed']})", expected=f"reset seeds {want}", got=f"{rec['env_reset_seeds']}",
                 hint="for i in range(n_episodes): obs, info = env.reset(seed=seed + i)")
        if rec["agent_reset_seeds"] != want:
            fail(f"expected_mistakes must reset the policy at the start of every episode with the same seed "
                 f"({name} case)", expected=f"policy.reset({want[0]}), policy.reset({want[1] if len(want) > 1 else '...'}), ...",
                 got=f"policy.reset called with {rec['agent_reset_seeds'] or 'nothing'}",
                 hint="call policy.reset(seed + i) right after env.reset(seed=seed + i) (a stochastic policy "
                      "draws its randomness from it)")
        if any(s > rec["horizon"] for s in rec["steps"]):
            fail(f"expected_mistakes stepped beyond the horizon ({name} case, horizon={rec['horizon']})",
                 expected=f"at most {rec['horizon']} steps per episode", got=f"{max(rec['steps'])} steps",
                 hint="for t in range(horizon): ... and stop early only when the episode ends")
        if not rec["env_took_learner_actions"]:
            fail(f"the environment was not stepped with the policy's actions ({name} case)",
                 expected="env.step(policy.act(obs)): the learner drives", got="other actions (the expert's?)",
                 hint="mistakes are counted in the states the *learner* reaches: act with the policy, compare its "
                      "action with expert.label(obs), then step the env with the policy's action")
    # 2. the cases whose value is known by construction
    for name in ("expert", "always_wrong", "lava", "goal", "beyond_horizon"):
        rec = data[name]
        value, known, T = rec["value"], rec["known"], rec["horizon"]
        if close(value, known, rtol=0, atol=1e-9):
            continue
        hint = _SPEC
        ended_early = rec["steps"] and max(rec["steps"]) < T
        if value > known and ended_early and name in ("expert", "goal"):
            hint = ("an episode that reaches the goal (info['success']) is over: its remaining steps are no "
                    "mistakes; only a failure (lava) counts the rest of the horizon")
        elif name == "expert":
            hint = "a policy that always takes expert.label(obs) makes no mistake: compare the two actions as integers"
        elif name == "always_wrong" and close(value, known * rec["n"], rtol=0, atol=1e-9):
            hint = "return the mean over the episodes, not the sum"
        elif name == "lava":
            hint = ("after the episode ends in the lava (terminated and not info['success']) the remaining "
                    "horizon - (t + 1) steps count as mistakes: the lava is absorbing and no action there is the expert's")
        elif name == "beyond_horizon":
            hint = "count only the first `horizon` steps: for t in range(horizon)"
        what = {"expert": "the expert itself as the learner", "always_wrong": "a learner that is always wrong",
                "lava": "a learner that walks into the lava at its second step",
                "goal": "one mistake, then the expert's way to the goal",
                "beyond_horizon": "a single mistake after the horizon"}[name]
        fail(f"expected_mistakes of {what} is {known:g} (horizon {T}), by construction",
             expected=known, got=value, hint=hint)
    # 3. slips: the fatal step is a mistake only if the learner's action there differed from the expert's
    for name, rec in data.items():
        if "episodes" not in rec:
            continue
        T, eps = rec["horizon"], rec["episodes"]
        right = float(np.mean([sum(not m for m in ep["matched"]) + (T - len(ep["matched"]) if ep["failed"] else 0)
                               for ep in eps])) if eps else 0.0
        blamed = sum(1 for ep in eps if ep["failed"] and ep["matched"] and ep["matched"][-1])
        if close(rec["value"], right, rtol=1e-9, atol=1e-9):
            continue
        if blamed and close(rec["value"], right + blamed / len(eps), rtol=1e-9, atol=1e-9):
            fail(f"expected_mistakes counts the fatal step as a mistake whatever the learner did there ({name} case: "
                 f"slip {rec['slip']}, horizon {T}, {len(eps)} episodes, {blamed} of which slipped into the lava "
                 "on the expert's own action)", expected=right, got=rec["value"],
                 hint="a step is a mistake when policy.act(obs) != expert.label(obs), also the step that ends in the "
                      "lava (a slip can take the expert's action there); after the failure add the horizon - (t + 1) "
                      "remaining steps")
        fail(f"expected_mistakes on a slippery map is wrong ({name} case: slip {rec['slip']}, horizon {T}, "
             f"{len(eps)} episodes, {sum(ep['failed'] for ep in eps)} failed)", expected=right, got=rec["value"],
             hint=_SPEC)
    # 4. seeded stochastic learners: the reference value
    for name in ("horizon_one", "stochastic"):
        rec, ref = data[name], expected[name]
        if not close(rec["value"], ref["value"], rtol=1e-7, atol=1e-10):
            fail(f"expected_mistakes of a seeded stochastic learner differs from the reference ({name} case, "
                 f"horizon {rec['horizon']}, {rec['n']} episodes, seed {rec['seed']})",
                 expected=ref["value"], got=rec["value"], hint=_SPEC)


# ====================================================================== registry

CHECKS: dict[str, Check] = {
    "state_visitation": Check("state_visitation", ("state_visitation",), probe_state_visitation, judge_state_visitation,
                              points=3),
    "expected_mistakes": Check("expected_mistakes", ("expected_mistakes",), probe_expected_mistakes,
                               judge_expected_mistakes, points=4),
}


# ====================================================================== the notebook's front ends

check_state_visitation = front_end(CHECKS, "state_visitation", NOTEBOOK,
    "Check a student's ``state_visitation(trajectories, shape) -> (H, W)`` distribution.")
check_expected_mistakes = front_end(CHECKS, "expected_mistakes", NOTEBOOK,
    "Check a student's ``expected_mistakes(env, policy, expert, horizon, n_episodes, seed) -> float``.")
