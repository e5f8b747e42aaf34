"""Wrong answers to notebook 06 (DAgger), each a cell written out with a mistake (``wrong/__init__.py``)."""

from __future__ import annotations

from autograder import checks_06
from wrong.build import Wrong, edit, solution_path, written

NOTEBOOK = "06_dagger"
SOLUTION, CHECKS = solution_path(NOTEBOOK), checks_06.CHECKS
UNITS = ("dagger", "hg_dagger")
MINIMUM, NEIGHBOURS = 3, True

_DAGGER_SIG = "def dagger(env, expert, policy, fit_fn, demos, n_rounds, episodes_per_round, beta_schedule, seed):\n"
_HG_SIG = "def hg_dagger(env, expert, policy, fit_fn, demos, n_rounds, episodes_per_round, should_intervene, seed):\n"

_GOOD_DAGGER = """\
    dataset = demos
    fit_fn(policy, dataset)
    n_labels, history = 0, []
    for i in range(n_rounds):
        beta = float(beta_schedule(i))
        drives = [drive(env, policy, expert, seed=episode_seed(seed, i * episodes_per_round + j), beta=beta)
                  for j in range(episodes_per_round)]
        obs = np.concatenate([d.trajectory.obs for d in drives])
        labels = expert.label(obs)
        new = make_dataset(obs, labels, dataset.env_id, [len(d.trajectory) for d in drives])
        dataset = dataset.concat(new)
        fit_fn(policy, dataset)
        n_labels += len(obs)
        history.append({"round": i, "beta": beta, "n_labels": len(obs), "dataset_size": len(dataset),
                        "n_unsafe": sum(d.failed for d in drives)})
    return InteractiveResult(policy, dataset, n_labels, history)
"""

_GOOD_HG = """\
    dataset = demos
    fit_fn(policy, dataset)
    n_labels, history = 0, []
    for i in range(n_rounds):
        drives = [drive(env, policy, expert, seed=episode_seed(seed, i * episodes_per_round + j),
                        should_intervene=should_intervene) for j in range(episodes_per_round)]
        segments = [d.trajectory.obs[d.expert_drove] for d in drives]
        obs = np.concatenate(segments)
        if len(obs):
            labels = expert.label(obs)
            dataset = dataset.concat(make_dataset(obs, labels, dataset.env_id, [len(s) for s in segments]))
            fit_fn(policy, dataset)
        n_labels += len(obs)
        history.append({"round": i, "n_labels": len(obs), "dataset_size": len(dataset),
                        "n_interventions": sum(d.n_interventions for d in drives),
                        "n_unsafe": sum(d.failed for d in drives)})
    return InteractiveResult(policy, dataset, n_labels, history)
"""


def _dagger(name: str, says: str, **replace: str) -> Wrong:
    return written("dagger", _DAGGER_SIG)(name, says, edit(_GOOD_DAGGER, **replace))


def _hg(name: str, says: str, **replace: str) -> Wrong:
    return written("hg_dagger", _HG_SIG)(name, says, edit(_GOOD_HG, **replace))


CORPUS: tuple[Wrong, ...] = (
    # ---------------------------------------------------------------- dagger (the five, and more)
    _dagger("labels_with_learner_actions", "other than the expert's action",
            **{"labels = expert.label(obs)": "labels = np.concatenate([d.trajectory.act for d in drives])"}),
    _dagger("replaces_the_dataset", "must grow every round",
            **{"dataset = dataset.concat(new)": "dataset = demos.concat(new)"}),
    _dagger("expert_regardless_of_beta", "regardless of beta", **{"beta=beta)": "beta=1.0)"}),
    _dagger("never_retrains", "retrain the policy after every round",
            **{"        fit_fn(policy, dataset)\n        n_labels": "        n_labels"}),
    _dagger("drops_the_demonstrations", "dropped the demonstrations",
            **{"    dataset = demos\n    fit_fn(policy, dataset)\n": "    fit_fn(policy, demos)\n    dataset = None\n",
               "dataset = dataset.concat(new)": "dataset = new if dataset is None else dataset.concat(new)",
               "new = make_dataset(obs, labels, dataset.env_id,": "new = make_dataset(obs, labels, demos.env_id,"}),
    _dagger("labels_the_demonstrations", "exactly the states the rolled-out policy visited",
            **{"labels = expert.label(obs)": "obs = demos.obs\n        labels = expert.label(obs)",
               "[len(d.trajectory) for d in drives])": "None)"}),
    _dagger("counts_the_demos_as_labels", "n_expert_labels", **{"n_labels, history = 0, []": "n_labels, history = len(demos), []"}),
    _dagger("no_initial_behavior_cloning", "before training it",
            **{"    dataset = demos\n    fit_fn(policy, dataset)\n": "    dataset = demos\n"}),
    # 0 < beta < 1: a mixture per step, with probability beta for the expert
    _dagger("coin_per_episode", "coin per episode",
            **{"beta=beta)": "beta=float(np.random.default_rng([seed, i, j]).random() < beta))"}),
    _dagger("one_minus_beta", "with probability beta", **{"beta=beta)": "beta=1.0 - beta)"}),
    # the retrained learner drives the next round, not a copy of the behavior-cloned one
    _dagger("frozen_bc_copy_drives", "not the retrained policy",
            **{"    n_labels, history = 0, []\n": "    import copy\n    learner = copy.deepcopy(policy)\n    n_labels, history = 0, []\n",
               "drive(env, policy, expert,": "drive(env, learner, expert,"}),
    _dagger("retrains_once_at_the_end", "retrain the policy after every round",
            **{"        fit_fn(policy, dataset)\n        n_labels": "        n_labels",
               "    return InteractiveResult": "    fit_fn(policy, dataset)\n    return InteractiveResult"}),
    # the episodes' seeds
    _dagger("same_seeds_every_round", "wrong seeds", **{"episode_seed(seed, i * episodes_per_round + j)": "episode_seed(seed, j)"}),
    _dagger("seed_plus_index", "wrong seeds",
            **{"seed=episode_seed(seed, i * episodes_per_round + j)": "seed=seed + i * episodes_per_round + j"}),
    # history, round by round
    _dagger("history_rounds_from_one", "['round']", **{'{"round": i,': '{"round": i + 1,'}),
    _dagger("history_size_before_aggregating", "['dataset_size']",
            **{"        dataset = dataset.concat(new)\n": "        size = len(dataset)\n        dataset = dataset.concat(new)\n",
               '"dataset_size": len(dataset)': '"dataset_size": size'}),
    _dagger("history_labels_so_far", "['n_labels']",
            **{'"n_labels": len(obs), "dataset_size"': '"n_labels": n_labels, "dataset_size"'}),
    _dagger("n_unsafe_never_counted", "['n_unsafe']", **{'"n_unsafe": sum(d.failed for d in drives)': '"n_unsafe": 0'}),
    _dagger("n_unsafe_counts_unfinished_episodes", "['n_unsafe']",
            **{"sum(d.failed for d in drives)": "sum(not d.trajectory.success for d in drives)"}),
    # ---------------------------------------------------------------- hg_dagger
    _hg("labels_every_visited_state", "exactly the states where the expert drove",
        **{"segments = [d.trajectory.obs[d.expert_drove] for d in drives]": "segments = [d.trajectory.obs for d in drives]"}),
    _hg("labels_the_learner_segments", "exactly the states where the expert drove",
        **{"d.trajectory.obs[d.expert_drove]": "d.trajectory.obs[~d.expert_drove]"}),
    _hg("ignores_should_intervene", "should_intervene",
        **{"should_intervene=should_intervene)": "beta=0.0)"}),
    _hg("counts_intervention_steps", "n_interventions",
        **{"sum(d.n_interventions for d in drives)": "sum(int(d.expert_drove.sum()) for d in drives)"}),
    _hg("hg_drops_the_demonstrations", "dropped the demonstrations",
        **{"dataset = dataset.concat(make_dataset(": "dataset = (make_dataset(",
           "[len(s) for s in segments]))": "[len(s) for s in segments]))"}),
    _hg("labels_with_learner_predictions", "other than the expert's action",
        **{"labels = expert.label(obs)": "labels = policy.act(torch.as_tensor(obs)).numpy()"}),
    _hg("hg_no_initial_behavior_cloning", "before training it on the demonstrations",
        **{"    dataset = demos\n    fit_fn(policy, dataset)\n": "    dataset = demos\n"}),
    _hg("hg_retrains_once_at_the_end", "retrain the policy after every round",
        **{"            fit_fn(policy, dataset)\n": "",
           "    return InteractiveResult": "    fit_fn(policy, dataset)\n    return InteractiveResult"}),
    _hg("hg_frozen_bc_copy_drives", "not the retrained policy",
        **{"    n_labels, history = 0, []\n": "    import copy\n    learner = copy.deepcopy(policy)\n    n_labels, history = 0, []\n",
           "drive(env, policy, expert,": "drive(env, learner, expert,"}),
    _hg("hg_same_seeds_every_round", "wrong seeds", **{"episode_seed(seed, i * episodes_per_round + j)": "episode_seed(seed, j)"}),
    _hg("hg_history_rounds_from_one", "['round']", **{'{"round": i,': '{"round": i + 1,'}),
    _hg("hg_n_unsafe_never_counted", "['n_unsafe']", **{'"n_unsafe": sum(d.failed for d in drives)': '"n_unsafe": 0'}),
    _hg("hg_history_labels_so_far", "['n_labels']",
        **{'"n_labels": len(obs), "dataset_size"': '"n_labels": n_labels, "dataset_size"'}),
    _hg("hg_size_of_the_new_labels_only", "['dataset_size']",
        **{'"dataset_size": len(dataset)': '"dataset_size": len(demos) + len(obs)'}),
)

# correct answers written another way: the checks must accept them
_RIGHT: dict[str, tuple[str, str]] = {
    # one episode at a time: drive, label, aggregate; one retraining per round
    "dagger_per_episode_loop": ("dagger", _DAGGER_SIG + """\
    fit_fn(policy, demos)
    dataset, n_labels, history = demos, 0, []
    for i in range(n_rounds):
        beta, n_round, unsafe = beta_schedule(i), 0, 0
        for j in range(episodes_per_round):
            d = drive(env, policy, expert, seed=episode_seed(seed, i * episodes_per_round + j), beta=beta)
            states = d.trajectory.obs
            dataset = dataset.concat(make_dataset(states, expert.label(states), dataset.env_id, [len(states)]))
            n_round += len(states)
            unsafe += int(d.failed)
        fit_fn(policy, dataset)
        n_labels += n_round
        history.append(dict(round=i, beta=beta, n_labels=n_round, dataset_size=len(dataset), n_unsafe=unsafe,
                            success=None))
    return InteractiveResult(policy=policy, dataset=dataset, n_expert_labels=n_labels, history=history)
"""),
    # the rollouts use a copy of the learner, taken afresh after every retraining, and a label counter
    "dagger_fresh_copy_and_label_counter": ("dagger", _DAGGER_SIG + """\
    import copy
    from course_il.interactive import LabelCounter

    teacher = LabelCounter(expert)
    dataset = demos
    fit_fn(policy, dataset)
    history = []
    for i in range(n_rounds):
        learner = copy.deepcopy(policy)          # the newest learner, frozen for this round's rollouts
        drives = [drive(env, learner, teacher, seed=episode_seed(seed, i * episodes_per_round + j),
                        beta=beta_schedule(i)) for j in range(episodes_per_round)]
        before = teacher.n_labels
        for d in drives:
            dataset = dataset.concat(make_dataset(d.trajectory.obs, teacher.label(d.trajectory.obs), dataset.env_id))
        fit_fn(policy, dataset)
        history.append({"round": np.int64(i), "beta": np.float32(beta_schedule(i)),
                        "n_labels": teacher.n_labels - before, "dataset_size": len(dataset),
                        "n_unsafe": int(np.sum([d.failed for d in drives]))})
    return InteractiveResult(policy, dataset, teacher.n_labels, history)
"""),
    # one episode at a time, and a retraining every round even when nothing was added
    "hg_dagger_per_episode_loop": ("hg_dagger", _HG_SIG + """\
    dataset = demos
    fit_fn(policy, dataset)
    n_labels, history = 0, []
    for i in range(n_rounds):
        added = interventions = unsafe = 0
        for j in range(episodes_per_round):
            d = drive(env, policy, expert, seed=episode_seed(seed, i * episodes_per_round + j),
                      should_intervene=should_intervene)
            states = d.trajectory.obs[d.expert_drove]
            if len(states):
                dataset = dataset.concat(make_dataset(states, expert.label(states), dataset.env_id))
            added += len(states)
            interventions += d.n_interventions
            unsafe += d.failed
        fit_fn(policy, dataset)
        n_labels += added
        history.append({"round": i, "n_labels": added, "dataset_size": len(dataset),
                        "n_interventions": interventions, "n_unsafe": unsafe})
    return InteractiveResult(policy, dataset, n_labels, history)
"""),
}
RIGHT: dict[str, dict[str, str]] = {name: {cell: code} for name, (cell, code) in _RIGHT.items()}
