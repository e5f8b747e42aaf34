"""Wrong answers to notebook 05 (covariate shift), each a cell written out with a mistake (``wrong/__init__.py``)."""

from __future__ import annotations

from functools import partial

from autograder import checks_05
from wrong.build import Wrong, edit, solution_path, written

NOTEBOOK = "05_covariate_shift"
SOLUTION, CHECKS = solution_path(NOTEBOOK), checks_05.CHECKS
UNITS = ("state_visitation", "expected_mistakes")
MINIMUM, NEIGHBOURS = 3, True

_visit = written("state_visitation", "import numpy as np\n\ndef state_visitation(trajectories, shape):\n")
_MISTAKES_SIG = "def expected_mistakes(env, policy, expert, horizon, n_episodes, seed):\n"
_mistakes = written("expected_mistakes", _MISTAKES_SIG)


_GOOD_VISIT = """\
    counts = np.zeros(shape, dtype=np.float64)
    for traj in trajectories:
        pos = np.asarray(traj.agent_pos)[:-1]
        cols = np.floor(pos[:, 0]).astype(np.int64)
        rows = np.floor(pos[:, 1]).astype(np.int64)
        np.add.at(counts, (rows, cols), 1.0)
    return counts / counts.sum()
"""

_GOOD_MISTAKES = """\
    total = 0
    for i in range(n_episodes):
        obs, info = env.reset(seed=seed + i)
        policy.reset(seed + i)
        mistakes = 0
        for t in range(horizon):
            act = policy.act(obs)
            if int(act) != int(expert.label(obs)):
                mistakes += 1
            obs, reward, terminated, truncated, info = env.step(act)
            if terminated and not info["success"]:
                mistakes += horizon - (t + 1)
            if terminated or truncated:
                break
        total += mistakes
    return total / n_episodes
"""


_v = partial(edit, _GOOD_VISIT)  # _GOOD_VISIT with old=new edits


_m = partial(edit, _GOOD_MISTAKES)  # _GOOD_MISTAKES with old=new edits


CORPUS: tuple[Wrong, ...] = (
    # ---------------------------------------------------------------- state_visitation
    _visit("includes_final_position", "final position", _v(**{"[:-1]": ""})),
    _visit("unnormalised_counts", "visit counts", _v(**{"return counts / counts.sum()": "return counts"})),
    _visit("row_col_swapped", "swapped", _v(**{"(rows, cols), 1.0)": "(cols, rows), 1.0)"})),
    _visit("transposed_shape", "rows first", _v(**{"np.zeros(shape,": "np.zeros(shape[::-1],",
                                                   "(rows, cols), 1.0)": "(cols, rows), 1.0)"})),
    _visit("per_trajectory_average", "averages per trajectory",
           "    dists = []\n" + _v(**{"    counts = np.zeros(shape, dtype=np.float64)\n    for traj in trajectories:\n":
                                     "    for traj in trajectories:\n        counts = np.zeros(shape, dtype=np.float64)\n",
                                     "        np.add.at(counts, (rows, cols), 1.0)\n":
                                     "        np.add.at(counts, (rows, cols), 1.0)\n        dists.append(counts / counts.sum())\n",
                                     "    return counts / counts.sum()": "    return np.mean(dists, axis=0)"})),
    _visit("fancy_index_add", "once per trajectory", _v(**{"np.add.at(counts, (rows, cols), 1.0)":
                                                           "counts[rows, cols] += 1.0"})),
    _visit("round_not_floor", "np.floor", _v(**{"np.floor(pos[:, 0])": "np.round(pos[:, 0])",
                                                          "np.floor(pos[:, 1])": "np.round(pos[:, 1])"})),
    # ---------------------------------------------------------------- expected_mistakes
    _mistakes("no_lava_remainder", "remaining", _m(**{"                mistakes += horizon - (t + 1)\n": "                pass\n"})),
    _mistakes("remainder_after_success_too", "reaches the goal",
              _m(**{"if terminated and not info[\"success\"]:": "if terminated:"})),
    _mistakes("ignores_horizon", "beyond the horizon",
              _m(**{"for t in range(horizon):": "for t in range(10_000):"})),
    _mistakes("sum_not_mean", "not the sum", _m(**{"return total / n_episodes": "return float(total)"})),
    _mistakes("same_seed_every_episode", "seed + i",
              _m(**{"env.reset(seed=seed + i)": "env.reset(seed=seed)", "policy.reset(seed + i)": "policy.reset(seed)"})),
    _mistakes("never_resets_policy", "reset the policy", _m(**{"        policy.reset(seed + i)\n": ""})),
    _mistakes("expert_drives", "learner",
              _m(**{"obs, reward, terminated, truncated, info = env.step(act)":
                    "obs, reward, terminated, truncated, info = env.step(expert.label(obs))"})),
    _mistakes("off_by_one_horizon", "beyond the horizon",
              _m(**{"for t in range(horizon):": "for t in range(horizon + 1):"})),
    # the step that ends in the lava is a mistake only if the learner's action there was not the expert's: with
    # slip > 0 the expert's own action can slip into the lava
    _mistakes("fatal_step_always_a_mistake", "fatal step as a mistake whatever the learner did",
              _m(**{"            if int(act) != int(expert.label(obs)):\n                mistakes += 1\n"
                    "            obs, reward, terminated, truncated, info = env.step(act)\n":
                    "            wrong = int(act) != int(expert.label(obs))\n"
                    "            obs, reward, terminated, truncated, info = env.step(act)\n"
                    "            if wrong or (terminated and not info[\"success\"]):\n                mistakes += 1\n"})),
    _mistakes("failure_counts_from_the_fatal_step", "fatal step as a mistake whatever the learner did",
              _m(**{"            if int(act) != int(expert.label(obs)):\n                mistakes += 1\n"
                    "            obs, reward, terminated, truncated, info = env.step(act)\n"
                    "            if terminated and not info[\"success\"]:\n                mistakes += horizon - (t + 1)\n":
                    "            label = int(expert.label(obs))\n"
                    "            obs, reward, terminated, truncated, info = env.step(act)\n"
                    "            if terminated and not info[\"success\"]:\n"
                    "                mistakes += horizon - t  # this step and every later one\n"
                    "                break\n"
                    "            if int(act) != label:\n                mistakes += 1\n"})),
)

# correct answers written another way: the checks must accept them
_RIGHT_MISTAKES: dict[str, str] = {
    # a while loop, counting the remaining steps from how many were taken
    "while_loop": _MISTAKES_SIG + """\
    counts = []
    for i in range(n_episodes):
        obs, _ = env.reset(seed=seed + i)
        policy.reset(seed + i)
        steps, wrong, done = 0, 0, False
        while steps < horizon and not done:
            action = policy.act(obs)
            wrong += int(action != expert.label(obs))
            obs, _, terminated, truncated, info = env.step(action)
            steps += 1
            done = terminated or truncated
            if terminated and not info["success"]:
                wrong += horizon - steps
        counts.append(wrong)
    return sum(counts) / len(counts)
""",
    # the mistakes first, per step, then the absorbing lava as a padding of the episode's list
    "per_step_list": _MISTAKES_SIG + """\
    import numpy as np

    per_episode = []
    for i in range(n_episodes):
        obs, info = env.reset(seed=seed + i)
        policy.reset(seed + i)
        flags = []
        for _ in range(horizon):
            a = policy.act(obs)
            flags.append(a != expert.label(obs))
            obs, _, terminated, truncated, info = env.step(a)
            if terminated or truncated:
                if terminated and not info["success"]:
                    flags += [True] * (horizon - len(flags))
                break
        per_episode.append(np.sum(flags))
    return float(np.mean(per_episode))
""",
}
RIGHT: dict[str, dict[str, str]] = {name: {"expected_mistakes": code} for name, code in _RIGHT_MISTAKES.items()}
