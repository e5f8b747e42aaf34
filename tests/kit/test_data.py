"""Datasets: validation, access, batching, combining, files and their failures, collection."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest
import torch

from course_il.data import (
    EPISODE_KEYS,
    SCHEMA_VERSION,
    Dataset,
    DatasetError,
    collect_demos,
    collect_trajectories,
    resolve_demonstrators,
)
from course_il.experts.base import Demonstrators

GRID = "course_il/GridWorld-v0"


def make_dataset(lengths=(3, 5, 2), discrete: bool = False, env_id: str = GRID, seed: int = 0) -> Dataset:
    rng = np.random.default_rng(seed)
    n = sum(lengths)
    obs = rng.standard_normal((n, 4)).astype(np.float32)
    act = rng.integers(0, 4, n) if discrete else rng.uniform(-1, 1, (n, 2)).astype(np.float32)
    e = len(lengths)
    md = {
        "env_id": env_id,
        "demonstrators": "left:0.5,right:0.5",
        "demonstrator_weights": {"left": 0.5, "right": 0.5},
        "seed": seed,
        "episode_seeds": [100 + i for i in range(e)],
        "styles": ["left", "right"] * (e // 2) + ["left"] * (e % 2),
        "modes": ["left", "right"] * (e // 2) + ["left"] * (e % 2),
        "successes": [True] * (e - 1) + [False],
        "end_reasons": ["goal"] * (e - 1) + ["time_limit"],
    }
    return Dataset(obs, act, np.cumsum(lengths), md)


# ---------------------------------------------------------------- the dataset itself


def test_episodes_lengths_and_counts() -> None:
    d = make_dataset()
    assert (len(d), d.n_episodes, d.discrete) == (10, 3, False)
    np.testing.assert_array_equal(d.episode_lengths(), [3, 5, 2])
    np.testing.assert_array_equal(d.episode_starts(), [0, 3, 8])
    obs, act = d.episode(1)
    np.testing.assert_array_equal(obs, d.obs[3:8])
    np.testing.assert_array_equal(act, d.act[3:8])
    np.testing.assert_array_equal(d.episode(-1)[0], d.obs[8:])
    with pytest.raises(IndexError, match="3 episodes"):
        d.episode(3)
    assert d.mode_counts() == {"left": 2, "right": 1}
    assert d.success_rate() == pytest.approx(2 / 3)
    assert d.metadata["schema_version"] == SCHEMA_VERSION and "created" in d.metadata
    assert "3 episodes, 10 transitions" in d.summary()


def test_missing_metadata_is_filled_and_bad_arrays_are_refused() -> None:
    obs = np.zeros((4, 3), np.float32)
    d = Dataset(obs, np.zeros(4, np.int64), np.array([1, 4]), {"env_id": GRID})
    assert d.discrete and all(d.metadata[k] == [None, None] for k in EPISODE_KEYS)
    assert d.success_rate() is None and d.mode_counts() == {}
    with pytest.raises(ValueError, match="float32"):
        Dataset(obs.astype(np.float64), np.zeros(4, np.int64), np.array([4]), {"env_id": GRID})
    with pytest.raises(ValueError, match="one row per transition"):
        Dataset(obs, np.zeros((3, 2), np.float32), np.array([4]), {"env_id": GRID})
    with pytest.raises(ValueError, match="ending at N=4"):
        Dataset(obs, np.zeros(4, np.int64), np.array([1, 3]), {"env_id": GRID})
    with pytest.raises(ValueError, match="strictly increasing"):
        Dataset(obs, np.zeros(4, np.int64), np.array([2, 2, 4]), {"env_id": GRID})
    with pytest.raises(ValueError, match="int64 discrete"):
        Dataset(obs, np.zeros(4, np.float32), np.array([4]), {"env_id": GRID})
    with pytest.raises(ValueError, match="env_id"):
        Dataset(obs, np.zeros(4, np.int64), np.array([4]), {})
    with pytest.raises(ValueError, match="one entry per episode"):
        Dataset(obs, np.zeros(4, np.int64), np.array([4]), {"env_id": GRID, "modes": ["a", "b"]})
    with pytest.raises(TypeError, match="JSON"):
        Dataset(obs, np.zeros(4, np.int64), np.array([4]), {"env_id": GRID, "bad": object()})


def test_tensors_share_memory_and_keep_dtypes() -> None:
    d = make_dataset(discrete=True)
    obs, act = d.tensors()
    assert obs.dtype == torch.float32 and act.dtype == torch.int64
    assert obs.shape == (10, 4) and act.shape == (10,)
    assert obs.data_ptr() == d.obs.ctypes.data  # no copy
    assert d.tensors()[0] is obs


def test_sample_batch_is_deterministic_given_the_generator() -> None:
    d = make_dataset()
    a = d.sample_batch(64, torch.Generator().manual_seed(7))
    b = d.sample_batch(64, torch.Generator().manual_seed(7))
    c = d.sample_batch(64, torch.Generator().manual_seed(8))
    assert torch.equal(a[0], b[0]) and torch.equal(a[1], b[1])
    assert not torch.equal(a[0], c[0])
    assert a[0].shape == (64, 4) and a[1].shape == (64, 2)
    # each sampled pair is a row of the dataset, obs and act from the same row
    obs, act = d.tensors()
    rows = torch.cdist(a[0], obs).argmin(dim=1)
    assert torch.equal(act[rows], a[1])
    # the same rows as torch.randint on that generator
    idx = torch.randint(0, 10, (64,), generator=torch.Generator().manual_seed(7))
    assert torch.equal(obs[idx], a[0])


def test_sample_batch_is_uniform_with_replacement() -> None:
    d = make_dataset(lengths=(2, 2))
    obs, _ = d.sample_batch(20_000, torch.Generator().manual_seed(0))
    rows = torch.cdist(obs, d.tensors()[0]).argmin(dim=1)
    freq = torch.bincount(rows, minlength=4).double() / 20_000
    assert torch.allclose(freq, torch.full((4,), 0.25, dtype=torch.float64), atol=0.015)


def test_sample_batch_bad_arguments() -> None:
    d = make_dataset()
    with pytest.raises(ValueError, match="batch_size"):
        d.sample_batch(0, torch.Generator())
    with pytest.raises(TypeError, match="torch.Generator"):
        d.sample_batch(4, 0)


def test_subset_and_concat_keep_episodes_and_metadata_aligned() -> None:
    d = make_dataset()
    s = d.subset([2, 0, 0])
    np.testing.assert_array_equal(s.episode_lengths(), [2, 3, 3])
    np.testing.assert_array_equal(s.obs, np.concatenate([d.obs[8:], d.obs[:3], d.obs[:3]]))
    assert s.metadata["episode_seeds"] == [102, 100, 100] and s.metadata["successes"] == [False, True, True]
    with pytest.raises(IndexError):
        d.subset([3])

    other = make_dataset(lengths=(4,), seed=1)
    both = d.concat(other)
    assert (len(both), both.n_episodes) == (14, 4)
    np.testing.assert_array_equal(both.episode_ends, [3, 8, 10, 14])
    np.testing.assert_array_equal(both.episode(3)[1], other.act)
    assert both.metadata["episode_seeds"] == [100, 101, 102, 100]
    assert both.metadata["seed"] is None  # 0 and 1 differ
    assert both.metadata["demonstrators"] == "left:0.5,right:0.5"  # equal, kept
    with pytest.raises(ValueError, match="different envs"):
        d.concat(make_dataset(env_id="course_il/Highway-v0"))
    with pytest.raises(ValueError, match="different shapes"):
        d.concat(make_dataset(discrete=True))


# ---------------------------------------------------------------- files


@pytest.mark.parametrize("discrete", [False, True])
def test_round_trip_is_exact(tmp_path, discrete: bool) -> None:
    d = make_dataset(discrete=discrete)
    path = d.save(tmp_path / "demos.npz")
    back = Dataset.load(path, env_id="GridWorld")
    for name in ("obs", "act", "episode_ends"):
        a, b = getattr(d, name), getattr(back, name)
        assert a.dtype == b.dtype and a.shape == b.shape
        np.testing.assert_array_equal(a, b)
    assert back.metadata == d.metadata
    assert os.listdir(tmp_path) == ["demos.npz"]  # no temporary file left behind


def test_save_overwrites_atomically_and_checks_the_suffix(tmp_path) -> None:
    path = tmp_path / "sub" / "d.npz"
    make_dataset(lengths=(1,)).save(path)
    make_dataset(lengths=(2, 2)).save(path)
    assert Dataset.load(path).n_episodes == 2
    with pytest.raises(ValueError, match=r"\.npz"):
        make_dataset().save(tmp_path / "d.pt")


def _write_npz(path, **arrays) -> None:
    with open(path, "wb") as f:
        np.savez(f, **arrays)


def _meta(**kw) -> np.ndarray:
    md = {"env_id": GRID, "schema_version": SCHEMA_VERSION, **kw}
    return np.frombuffer(json.dumps(md).encode(), dtype=np.uint8)


def test_truncated_file(tmp_path) -> None:
    path = make_dataset(lengths=(50, 50)).save(tmp_path / "cut.npz")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(DatasetError, match=r"cut\.npz is truncated or corrupt.*collect it again"):
        Dataset.load(path)
    path.write_bytes(data[:10])
    with pytest.raises(DatasetError, match=r"cut\.npz is truncated or corrupt"):
        Dataset.load(path)
    path.write_bytes(b"")
    with pytest.raises(DatasetError, match=r"cut\.npz is empty"):
        Dataset.load(path)


def test_garbage_file(tmp_path) -> None:
    path = tmp_path / "garbage.npz"
    path.write_bytes(np.random.default_rng(0).bytes(300))
    with pytest.raises(DatasetError, match=r"garbage\.npz is not a course_il dataset"):
        Dataset.load(path)


def test_other_schema_version(tmp_path) -> None:
    path = tmp_path / "future.npz"
    d = make_dataset()
    _write_npz(path, obs=d.obs, act=d.act, episode_ends=d.episode_ends, metadata=_meta(schema_version=SCHEMA_VERSION + 1))
    with pytest.raises(DatasetError, match=rf"future\.npz uses dataset schema version {SCHEMA_VERSION + 1}.*reads version {SCHEMA_VERSION}"):
        Dataset.load(path)


def test_missing_key(tmp_path) -> None:
    path = tmp_path / "partial.npz"
    d = make_dataset()
    _write_npz(path, obs=d.obs, act=d.act, metadata=_meta())
    with pytest.raises(DatasetError, match=r"partial\.npz is not a course_il dataset: it has no episode_ends"):
        Dataset.load(path)


def test_wrong_env(tmp_path) -> None:
    path = make_dataset().save(tmp_path / "grid.npz")
    with pytest.raises(DatasetError, match=r"grid\.npz holds demonstrations for 'course_il/GridWorld-v0', not 'course_il/Highway-v0'.*collect Highway"):
        Dataset.load(path, env_id="Highway")


def test_other_broken_files(tmp_path) -> None:
    d = make_dataset()
    npy = tmp_path / "array.npz"
    with open(npy, "wb") as f:
        np.save(f, d.obs)
    with pytest.raises(DatasetError, match=r"array\.npz is a single \.npy array"):
        Dataset.load(npy)
    bad_json = tmp_path / "json.npz"
    _write_npz(bad_json, obs=d.obs, act=d.act, episode_ends=d.episode_ends, metadata=np.frombuffer(b"{not json", np.uint8))
    with pytest.raises(DatasetError, match=r"json\.npz is corrupt: its metadata is not valid JSON"):
        Dataset.load(bad_json)
    inconsistent = tmp_path / "ends.npz"
    _write_npz(inconsistent, obs=d.obs, act=d.act, episode_ends=np.array([3, 20]), metadata=_meta())
    with pytest.raises(DatasetError, match=r"ends\.npz is corrupt: episode_ends"):
        Dataset.load(inconsistent)
    with pytest.raises(FileNotFoundError, match=r"missing\.npz.*course-il collect"):
        Dataset.load(tmp_path / "missing.npz")


# ---------------------------------------------------------------- collection (GridWorld: 12-step episodes)


def test_resolve_demonstrators() -> None:
    assert resolve_demonstrators("GridWorld", "many").weights == {"left": 0.5, "right": 0.5}
    assert resolve_demonstrators(GRID, "one").weights == {"left": 1.0}
    assert resolve_demonstrators(GRID, "left:0.7,right:0.3").weights == {"left": 0.7, "right": 0.3}
    assert resolve_demonstrators(GRID, {"right": 2.0}).weights == {"right": 2.0}
    demos = Demonstrators({"left": 1.0})
    assert resolve_demonstrators(GRID, demos) is demos
    with pytest.raises(ValueError, match="no demonstrator style 'up'.*styles are left, right"):
        resolve_demonstrators(GRID, "left,up")


def test_collect_demos_is_deterministic_by_seed(capsys) -> None:
    a = collect_demos(GRID, "many", 12, seed=3)
    b = collect_demos(GRID, "many", 12, seed=3)
    c = collect_demos(GRID, "many", 12, seed=4)
    np.testing.assert_array_equal(a.obs, b.obs)
    np.testing.assert_array_equal(a.act, b.act)
    np.testing.assert_array_equal(a.episode_ends, b.episode_ends)
    assert {k: v for k, v in a.metadata.items() if k != "created"} == {k: v for k, v in b.metadata.items() if k != "created"}
    assert not set(a.metadata["episode_seeds"]) & set(c.metadata["episode_seeds"])
    assert a.metadata["styles"] != c.metadata["styles"]
    assert capsys.readouterr().err == ""  # no progress bar when stderr is not a terminal


def test_collect_demos_metadata_and_arrays() -> None:
    d = collect_demos("GridWorld", "many", 10, seed=0)
    md = d.metadata
    assert (md["env_id"], md["demonstrators"], md["demonstrator_weights"], md["seed"]) == (GRID, "left:0.5,right:0.5", {"left": 0.5, "right": 0.5}, 0)
    assert md["course_il_version"] and md["schema_version"] == SCHEMA_VERSION
    assert d.discrete and d.act.dtype == np.int64 and d.obs.dtype == np.float32
    assert all(md["successes"]) and set(md["end_reasons"]) == {"goal"}
    assert md["modes"] == md["styles"]  # on the pillar map each style goes its own way round
    # the per-episode seeds replay the episodes
    trajs = collect_trajectories(GRID, "many", 10, seed=0, progress=False)
    assert [t.seed for t in trajs] == md["episode_seeds"]
    np.testing.assert_array_equal(d.episode(4)[0], trajs[4].obs)


def test_mixture_shares() -> None:
    many = collect_demos(GRID, "many", 200, seed=0)
    share = many.mode_counts()["left"] / 200
    assert 0.4 <= share <= 0.6
    # the draws follow the weights: 70/30 gives about 140 left (binomial sd 6.5)
    skew = collect_demos(GRID, "left:0.7,right:0.3", 200, seed=0).metadata["styles"]
    assert 120 <= skew.count("left") <= 160
    one = collect_demos(GRID, "one", 30, seed=0)
    assert one.mode_counts() == {"left": 30}


def test_only_success_drops_failures(monkeypatch) -> None:
    import course_il.data as data

    real = data.rollout
    calls = []

    def flaky(env, agent, seed, **kw):
        traj = real(env, agent, seed, **kw)
        calls.append(seed)
        traj.success = len(calls) % 3 != 0  # every third episode "fails"
        return traj

    monkeypatch.setattr(data, "rollout", flaky)
    d = collect_demos(GRID, "one", 6, seed=0, only_success=True)
    assert d.n_episodes == 6 and all(d.metadata["successes"]) and len(calls) == 8
    assert len(set(d.metadata["episode_seeds"])) == 6
    monkeypatch.setattr(data, "rollout", lambda *a, **k: setattr(t := real(*a, **k), "success", False) or t)
    with pytest.raises(RuntimeError, match="only 0 of 12 expert episodes"):
        collect_trajectories(GRID, "one", 1, only_success=True, max_attempts=12)


def test_collect_bad_arguments() -> None:
    with pytest.raises(ValueError, match="n_episodes"):
        collect_demos(GRID, "one", 0)
    with pytest.raises(ValueError, match="seed"):
        collect_demos(GRID, "one", 1, seed=-1)
    with pytest.raises(ValueError, match="unknown environment"):
        collect_demos("Nowhere", "one", 1)
