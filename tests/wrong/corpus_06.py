"""Typical wrong answers to notebook 06's exercises, with what their check must say.

Each entry replaces the body of one solution cell (``cell``: its grade_id) in a
copy of ``solutions/06_dagger.ipynb``. ``check`` names the check that must
reject it and ``says`` a phrase its message must contain (case-insensitive).
"""

from __future__ import annotations

from wrong.corpus_01 import Wrong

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


def _edit(src: str, **replace: str) -> str:
    for old, new in replace.items():
        old = old.replace("__", " ")
        assert old in src, old
        src = src.replace(old, new)
    return src


def _dagger(name: str, says: str, **replace: str) -> Wrong:
    return Wrong(name, "dagger", "dagger", says, _DAGGER_SIG + _edit(_GOOD_DAGGER, **replace))


def _hg(name: str, says: str, **replace: str) -> Wrong:
    return Wrong(name, "hg_dagger", "hg_dagger", says, _HG_SIG + _edit(_GOOD_HG, **replace))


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
)
