"""DAgger and HG-DAgger (notebook 06): what one run costs, end to end.

With the reference ``dagger`` / ``hg_dagger`` from ``solutions/`` and the full
DAgger recipe (``course_il.interactive.DAGGER_FULL``): one DAgger run on the
lava corridor (MLP classification policy, error rate epsilon) and one DAgger and
one HG-DAgger run on the Highway (MLP regression policy), each from a few
demonstrations. Reported: wall-clock seconds of the run, expert labels, unsafe
events during collection, success of the final policy, and the interactive
rollout speed (``course_il.interactive.drive`` steps/s, learner and expert
together). Goal (issue 11): a run well under the ~3 minutes a well-known
course's DAgger homework took for one task on these machines (here: <= 60 s).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch

TITLE = "DAgger / HG-DAgger: seconds per run, labels, unsafe events, final success"
GOAL_SECONDS = 60.0
ROOT = Path(__file__).resolve().parents[1]


def bench(seconds: float = 1.0, seed: int = 0) -> list[dict]:
    import gymnasium as gym

    from course_il.evaluate import evaluate
    from course_il.exercises import load
    from course_il.experts import make_expert
    from course_il.interactive import DAGGER_FULL as R
    from course_il.interactive import constant_beta, drive, expert_demos, make_fit, unsafe_state
    from course_il.policies import TorchAgent, policy_for_env
    from course_il.policies.discrete import CellTableAgent, make_discrete_policy
    from course_il.rollout import episode_seed, rollout

    torch.set_num_threads(1)
    ex = load(ROOT / "solutions" / "06_dagger.ipynb")
    rows = []

    grid = gym.make("course_il/GridWorld-v0", map_name="lava_corridor")
    expert = make_expert(grid, "left")
    demos = expert_demos(grid, expert, R.n_demos, seed=seed)
    policy = make_discrete_policy("mlp", demos.obs.shape[1], hidden=R.hidden, depth=R.depth, seed=seed,
                                  epsilon=R.epsilon)
    t0 = time.perf_counter()
    res = ex.dagger(grid, expert, policy, make_fit(n_steps=R.round_steps, seed=seed), demos, R.n_rounds,
                    R.episodes_per_round, constant_beta(0.0), seed)
    run_s = time.perf_counter() - t0
    agent = CellTableAgent.from_policy(policy, grid)
    success = np.mean([rollout(grid, agent, episode_seed(900, i)).success for i in range(200)])
    t0, steps = time.perf_counter(), 0
    while time.perf_counter() - t0 < seconds:
        steps += len(drive(grid, policy, expert, seed=steps, beta=0.5).trajectory)
    rows.append({"what": "DAgger, lava corridor", "run s": round(run_s, 1), "labels": res.n_expert_labels,
                 "unsafe": res.n_unsafe, "success": f"{success:.0%}",
                 "drive steps/s": int(steps / (time.perf_counter() - t0)),
                 "met": "yes" if run_s <= GOAL_SECONDS else "MISSED"})

    def loss(pol, obs, act):
        return torch.nn.functional.mse_loss(pol(obs), act)

    hw = gym.make("course_il/Highway-v0")
    driver = make_expert(hw, "patient")
    demos = expert_demos(hw, driver, R.hw_demos, seed=seed)
    for name, fn, arg in (("DAgger, Highway", ex.dagger, constant_beta(0.0)), ("HG-DAgger, Highway", ex.hg_dagger,
                                                                            unsafe_state)):
        policy = policy_for_env("course_il/Highway-v0", hidden=R.hidden, depth=R.depth, seed=seed)
        t0 = time.perf_counter()
        res = fn(hw, driver, policy, make_fit(loss, n_steps=R.hw_round_steps, batch_size=256, lr=R.hw_round_lr, seed=seed),
                 demos, R.n_rounds, R.hw_episodes, arg, seed)
        run_s = time.perf_counter() - t0
        ev = evaluate("course_il/Highway-v0", TorchAgent(policy), n_episodes=R.hw_eval, seed=900)
        t0, steps = time.perf_counter(), 0
        while time.perf_counter() - t0 < seconds:
            steps += len(drive(hw, policy, driver, seed=steps, should_intervene=unsafe_state).trajectory)
        rows.append({"what": name, "run s": round(run_s, 1), "labels": res.n_expert_labels, "unsafe": res.n_unsafe,
                     "success": f"{ev.success_rate:.0%}", "drive steps/s": int(steps / (time.perf_counter() - t0)),
                     "met": "yes" if run_s <= GOAL_SECONDS else "MISSED"})
    return rows
