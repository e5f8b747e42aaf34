"""Minari datasets: ``Dataset.to_minari`` / ``from_minari``, Minari's own DataCollector, ``collect --format minari``."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

minari = pytest.importorskip("minari", reason="minari is not installed (the optional extra): pip install 'course_il[minari]'")

# Minari warns of metadata fields left empty by the hand-made datasets below
pytestmark = pytest.mark.filterwarnings("ignore::UserWarning:minari")

from course_il import cli  # noqa: E402
from course_il.data import Dataset, DatasetError, collect_demos, resolve_demonstrators  # noqa: E402
from course_il.envs import ENV_IDS  # noqa: E402
from course_il.experts import make_expert  # noqa: E402
from course_il.interactive import make_dataset  # noqa: E402
from course_il.rollout import episode_seed, rollout  # noqa: E402


@pytest.fixture(autouse=True)
def minari_store(tmp_path, monkeypatch):
    """Each test writes into its own Minari store, never ~/.minari."""
    root = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root


def _short(env_id: str) -> str:
    return env_id.split("/")[-1].removesuffix("-v0").lower()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_round_trip_keeps_arrays_and_metadata(env_id) -> None:
    demos = collect_demos(env_id, "many", 3, seed=1)
    name = f"course_il/{_short(env_id)}/many-v0"
    mds = demos.to_minari(name)
    assert mds.total_episodes == 3 and mds.total_steps == len(demos)
    assert mds.env_spec.id == env_id
    back = Dataset.from_minari(name)
    np.testing.assert_array_equal(back.obs, demos.obs)
    np.testing.assert_array_equal(back.act, demos.act)
    assert back.act.dtype == demos.act.dtype
    np.testing.assert_array_equal(back.episode_ends, demos.episode_ends)
    assert back.metadata.pop("minari_dataset_id") == name
    assert back.metadata == demos.metadata
    # what Minari adds: the last observation, rewards and the end flags, as the env gives them
    ep = mds[0]
    traj = rollout(gym.make(env_id), make_expert(env_id, demos.metadata["styles"][0]), demos.metadata["episode_seeds"][0])
    np.testing.assert_allclose(ep.observations[-1], traj.final_obs)
    np.testing.assert_allclose(ep.rewards, traj.reward)
    assert bool(ep.terminations[-1]) == traj.terminated and bool(ep.truncations[-1]) == traj.truncated


def test_minari_recovers_the_env_from_the_spec() -> None:
    collect_demos("PushT", "many", 2, seed=0).to_minari("course_il/pusht/many-v0")
    env = minari.load_dataset("course_il/pusht/many-v0").recover_environment()
    assert env.spec.id == "course_il/PushT-v0" and env.spec.max_episode_steps == 300
    obs, info = env.reset(seed=0)
    assert obs.shape == (5,) and "coverage" in info


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_a_dataset_of_minaris_own_data_collector_loads(env_id) -> None:
    pytest.importorskip("jax", reason="Minari's DataCollector needs jax: pip install 'minari[create]'")
    from course_il.experts import styles

    style = styles(env_id)[0]
    env = minari.DataCollector(gym.make(env_id))
    expert = make_expert(env, style)
    seeds = [episode_seed(5, i) for i in range(2)]
    for s in seeds:
        obs, _ = env.reset(seed=s)
        expert.reset(s)
        while True:
            obs, _, terminated, truncated, _ = env.step(expert.act(obs))
            if terminated or truncated:
                break
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Minari's notes on the author and email it was not given
        mds = env.create_dataset(f"course_il/{_short(env_id)}/collector-v0", algorithm_name=f"expert {style}")
    got = Dataset.from_minari(mds)
    want = [rollout(gym.make(env_id), make_expert(env_id, style), s) for s in seeds]
    np.testing.assert_array_equal(got.obs, np.concatenate([t.obs for t in want]))
    np.testing.assert_array_equal(got.act, np.concatenate([t.act for t in want]))
    assert got.metadata["episode_seeds"] == seeds
    # the env tracked the mode; replaying the recorded seeds gives it back
    assert got.metadata["modes"] == [t.mode for t in want]
    assert got.metadata["successes"] == [t.success for t in want]
    assert got.metadata["end_reasons"] == [t.end_reason for t in want]
    assert got.metadata["demonstrators"] == f"expert {style}" and got.metadata["styles"] == [None, None]


def _buffers(n_obs: int, act: np.ndarray):
    from minari.data_collector.episode_buffer import EpisodeBuffer

    t = len(act)
    return [EpisodeBuffer(id=0, observations=np.zeros((t + 1, n_obs), np.float32), actions=act,
                          rewards=np.zeros(t), terminations=np.zeros(t, bool), truncations=np.r_[np.zeros(t - 1, bool), True])]


def test_another_env_is_refused_with_the_env_it_was_recorded_in() -> None:
    collect_demos("ObstacleAvoid", "one", 1).to_minari("course_il/obstacleavoid/one-v0")
    with pytest.raises(DatasetError, match=r"recorded in 'course_il/ObstacleAvoid-v0', not 'course_il/Highway-v0'"):
        Dataset.from_minari("course_il/obstacleavoid/one-v0", env_id="Highway")


def test_a_dataset_of_a_foreign_env_is_refused() -> None:
    env = gym.make("CartPole-v1")
    minari.create_dataset_from_buffers("cartpole/random-v0", _buffers(4, np.zeros(5, np.int64)), env=env,
                                       author="t", author_email="t", code_permalink="t", description="t",
                                       eval_env=env)
    with pytest.raises(DatasetError, match=r"'CartPole-v1', which is not one of the kit's envs"):
        Dataset.from_minari("cartpole/random-v0")


def test_a_continuous_dataset_into_a_discrete_env_is_refused() -> None:
    box = gym.spaces.Box(-1, 1, (2,), np.float32)
    obs_space = gym.make("course_il/GridWorld-v0").observation_space
    minari.create_dataset_from_buffers("nospec/continuous-v0", _buffers(obs_space.shape[0], np.zeros((5, 2), np.float32)),
                                       observation_space=obs_space, action_space=box, author="t", author_email="t",
                                       code_permalink="t", description="t")
    with pytest.raises(DatasetError, match=r"holds continuous actions .* but course_il/GridWorld-v0 takes discrete actions Discrete\(4\)"):
        Dataset.from_minari("nospec/continuous-v0", env_id="GridWorld")


def test_a_missing_env_spec_asks_for_the_env() -> None:
    space = gym.make("course_il/ObstacleAvoid-v0")
    minari.create_dataset_from_buffers("nospec/obstacle-v0", _buffers(3, np.zeros((4, 2), np.float32)),
                                       observation_space=space.observation_space, action_space=space.action_space,
                                       author="t", author_email="t", code_permalink="t", description="t")
    with pytest.raises(DatasetError, match=r"has no env spec .* pass the env, e\.g\. Dataset\.from_minari\('nospec/obstacle-v0', env_id="):
        Dataset.from_minari("nospec/obstacle-v0")
    got = Dataset.from_minari("nospec/obstacle-v0", env_id="ObstacleAvoid")  # with the env named it loads
    assert got.env_id == "course_il/ObstacleAvoid-v0" and len(got) == 4 and got.metadata["modes"] == [None]


def test_an_unknown_id_says_how_to_make_one() -> None:
    with pytest.raises(DatasetError, match=r"no local Minari dataset 'course_il/none-v0'.*course-il collect ENV --format minari"):
        Dataset.from_minari("course_il/none-v0")


def test_labels_that_were_not_driven_cannot_be_written() -> None:
    demos = collect_demos("ObstacleAvoid", "one", 1, seed=0)
    flipped = Dataset(demos.obs, -demos.act, demos.episode_ends, dict(demos.metadata))
    with pytest.raises(DatasetError, match=r"episode 0 \(seed \d+\) .* does not replay: from step 1 the env gives other"):
        flipped.to_minari("course_il/obstacleavoid/flipped-v0")
    unseeded = make_dataset(demos.obs, demos.act, demos.env_id)
    with pytest.raises(DatasetError, match=r"episode 0 .* has no seed"):
        unseeded.to_minari("course_il/obstacleavoid/unseeded-v0")
    assert "course_il/obstacleavoid/flipped-v0" not in minari.list_local_datasets()


def test_an_existing_id_is_not_overwritten() -> None:
    demos = collect_demos("GridWorld", "one", 1)
    demos.to_minari("course_il/gridworld/one-v0")
    with pytest.raises(DatasetError, match=r"already exists .*minari delete course_il/gridworld/one-v0"):
        demos.to_minari("course_il/gridworld/one-v0")


def test_collect_format_minari(capsys) -> None:
    code = cli.main(["collect", "Highway", "-d", "many", "-n", "2", "--format", "minari", "--out", "course_il/highway/many-v0", "-q"])
    out, err = capsys.readouterr()
    assert code == 0 and err == ""
    assert out.strip().endswith("-> Minari dataset course_il/highway/many-v0")
    d = Dataset.from_minari("course_il/highway/many-v0", env_id="Highway")
    assert d.n_episodes == 2 and d.metadata["demonstrators"] == resolve_demonstrators("Highway", "many").describe()
    assert d.metadata["episode_seeds"] == [episode_seed(0, i) for i in range(2)]
    assert cli.main(["collect", "Highway", "-n", "2", "--format", "minari", "--out", "course_il/highway/many-v0", "-q"]) == 2
    assert "already exists" in capsys.readouterr().err
    assert cli.main(["collect", "Highway", "-n", "2", "--format", "minari", "--out", "demos.npz", "-q"]) == 2
    assert "--out is a Minari dataset id such as course_il/highway/" in capsys.readouterr().err


def test_a_teleoperated_dataset_round_trips() -> None:
    """The person's episodes (notebook 08's widget) are driven episodes: they replay, and keep style 'human'."""
    from course_il.teleop import TeleopSession

    def on_frame(session, obs, info):
        session.inputs.keys = {"ArrowRight"} if session.step % 6 else {"ArrowRight", "ArrowUp"}

    session = TeleopSession("ObstacleAvoid", fps=None, on_frame=on_frame, autostart=True)
    session.run(n_episodes=2)
    mine = session.dataset()
    mine.to_minari("course_il/obstacleavoid/human-v0")
    back = Dataset.from_minari("course_il/obstacleavoid/human-v0")
    np.testing.assert_array_equal(back.act, mine.act)
    assert back.metadata["styles"] == ["human", "human"] and back.metadata["modes"] == mine.metadata["modes"]
    with pytest.raises(DatasetError, match="has no seed|does not replay"):
        # the person's segments of a takeover alone are not whole driven episodes
        Dataset(mine.obs[1:], mine.act[1:], mine.episode_ends - 1, dict(mine.metadata)).to_minari("course_il/obstacleavoid/cut-v0")
