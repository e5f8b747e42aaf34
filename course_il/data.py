"""Demonstration datasets: collect them from the scripted experts, save, load, batch.

A :class:`Dataset` is the lecture's D = {(s_t, a_t)}: flat arrays of every
transition of every episode, plus the episode boundaries and a metadata dict
that says where the data came from (env id, demonstrator mix, seeds, and per
episode its style, mode, success and end reason).

Files are ``.npz`` archives holding the arrays ``obs``, ``act``,
``episode_ends`` and ``metadata`` (the metadata as UTF-8 JSON bytes, so loading
never needs pickle). ``SCHEMA_VERSION`` is bumped whenever that layout changes.
"""

from __future__ import annotations

import json
import os
import sys
import zipfile
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import torch

from course_il.experts.base import Demonstrators
from course_il.rollout import Trajectory, episode_seed, resolve_env_id, rollout

SCHEMA_VERSION = 1

#: metadata keys that hold one entry per episode (kept aligned by subset/concat)
EPISODE_KEYS = ("episode_seeds", "styles", "modes", "successes", "end_reasons")

_ARRAYS = ("obs", "act", "episode_ends", "metadata")


class DatasetError(ValueError):
    """A dataset file that cannot be used: corrupt, of another schema or env, or not a dataset."""


def _version() -> str:
    from course_il import __version__

    return __version__


def _to_json(value: Any) -> Any:
    """``json.dumps`` default: numpy scalars and arrays become plain Python."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"dataset metadata must be JSON data (numbers, strings, lists, dicts), got a {type(value).__name__}")


@dataclass(eq=False)
class Dataset:
    """Transitions of a set of episodes, flat, with episode boundaries.

    Attributes:
        obs: (N, O) float32, every observation at which an action was taken.
        act: (N, D) float32, or (N,) int64 for a discrete action space.
        episode_ends: (E,) int64, exclusive end offsets: episode ``i`` is rows
            ``episode_ends[i-1]:episode_ends[i]`` (from 0 for ``i = 0``).
        metadata: JSON data; always holds ``env_id``, ``schema_version``,
            ``course_il_version``, ``created``, ``demonstrators`` (the
            ``Demonstrators.describe()`` text), ``demonstrator_weights``, ``seed``
            and the per-episode lists of :data:`EPISODE_KEYS` (missing ones are
            filled with ``None``).
    """

    obs: np.ndarray
    act: np.ndarray
    episode_ends: np.ndarray
    metadata: dict[str, Any]
    _tensors: tuple[torch.Tensor, torch.Tensor] | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        obs, act, ends = np.asarray(self.obs), np.asarray(self.act), np.asarray(self.episode_ends)
        if obs.ndim != 2 or obs.dtype != np.float32:
            raise ValueError(f"obs must be a float32 array of shape (N, O), got {obs.dtype} of shape {obs.shape}")
        if act.ndim == 1:
            if not np.issubdtype(act.dtype, np.integer):
                raise ValueError(f"a 1-d act must hold int64 discrete actions, got {act.dtype}; continuous actions are (N, D) float32")
            act = act.astype(np.int64, copy=False)
        elif act.ndim == 2:
            if act.dtype != np.float32:
                raise ValueError(f"continuous act must be float32 of shape (N, D), got {act.dtype}")
        else:
            raise ValueError(f"act must be (N, D) float32 or (N,) int64, got shape {act.shape}")
        if act.shape[0] != obs.shape[0]:
            raise ValueError(f"obs and act must have one row per transition: obs has {obs.shape[0]}, act {act.shape[0]}")
        if ends.ndim != 1 or not (np.issubdtype(ends.dtype, np.integer) or ends.size == 0):
            raise ValueError(f"episode_ends must be a 1-d integer array, got {ends.dtype} of shape {ends.shape}")
        ends = ends.astype(np.int64, copy=False)
        n = obs.shape[0]
        if ends.size == 0:
            if n:
                raise ValueError(f"episode_ends is empty but there are {n} transitions")
        elif ends[0] < 1 or np.any(np.diff(ends) < 1) or ends[-1] != n:
            raise ValueError(
                f"episode_ends must be strictly increasing exclusive end offsets ending at N={n}, "
                f"got {ends[:5].tolist()}{' ...' if ends.size > 5 else ''} (last {ends[-1]})"
            )
        # contiguous and writable, so that tensors() can share the memory without a torch warning
        obs, act = (np.require(a, requirements=("C", "W")) for a in (obs, act))
        self.obs, self.act, self.episode_ends = obs, act, ends
        self.metadata = self._complete_metadata(self.metadata)

    def _complete_metadata(self, metadata: dict[str, Any]) -> dict[str, Any]:
        if not isinstance(metadata, dict) or not isinstance(metadata.get("env_id"), str):
            raise ValueError("metadata must be a dict with at least 'env_id', e.g. {'env_id': 'course_il/GridWorld-v0'}")
        md = {
            "schema_version": SCHEMA_VERSION,
            "course_il_version": _version(),
            "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "demonstrators": None,
            "demonstrator_weights": None,
            "seed": None,
            **metadata,
            "schema_version": SCHEMA_VERSION,  # what is in memory is always the current layout
        }
        e = self.n_episodes
        for key in EPISODE_KEYS:
            values = md.get(key)
            if values is None:
                values = [None] * e
            if len(values) != e:
                raise ValueError(f"metadata[{key!r}] must have one entry per episode ({e}), got {len(values)}")
            md[key] = list(values)
        # a JSON round trip: what is saved is exactly what loads, and bad values fail now, not at save
        return json.loads(json.dumps(md, default=_to_json))

    # ---------------------------------------------------------------- access

    @property
    def env_id(self) -> str:
        return self.metadata["env_id"]

    @property
    def n_episodes(self) -> int:
        return int(self.episode_ends.shape[0])

    @property
    def discrete(self) -> bool:
        """True if ``act`` holds discrete actions (N,) int64."""
        return self.act.ndim == 1

    def __len__(self) -> int:
        return int(self.obs.shape[0])

    def episode_starts(self) -> np.ndarray:
        """(E,) int64, the first row of each episode."""
        return np.concatenate([[0], self.episode_ends[:-1]]).astype(np.int64)

    def episode_lengths(self) -> np.ndarray:
        """(E,) int64."""
        return np.diff(np.concatenate([[0], self.episode_ends])).astype(np.int64)

    def episode(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Episode ``i`` (negative counts from the end): obs (T, O) and act (T, D) or (T,)."""
        e = self.n_episodes
        if not -e <= i < e:
            raise IndexError(f"episode {i} out of range: this dataset has {e} episodes")
        i %= e
        start = 0 if i == 0 else int(self.episode_ends[i - 1])
        end = int(self.episode_ends[i])
        return self.obs[start:end], self.act[start:end]

    def mode_counts(self) -> dict[str, int]:
        """How many episodes went each way (from ``metadata["modes"]``)."""
        return dict(Counter(m for m in self.metadata["modes"] if m is not None))

    def success_rate(self) -> float | None:
        """Share of successful episodes, or None if unknown."""
        s = [x for x in self.metadata["successes"] if x is not None]
        return float(np.mean(s)) if s else None

    def summary(self) -> str:
        """One line: episodes, transitions, demonstrators, success rate, modes."""
        rate = self.success_rate()
        modes = ", ".join(f"{m} {c}" for m, c in sorted(self.mode_counts().items()))
        return (
            f"{self.n_episodes} episodes, {len(self)} transitions of {self.env_id}"
            f" from {self.metadata['demonstrators'] or 'unknown demonstrators'}"
            + (f", success {100 * rate:.1f}%" if rate is not None else "")
            + (f", modes: {modes}" if modes else "")
        )

    def __repr__(self) -> str:
        return f"Dataset({self.summary()})"

    # ---------------------------------------------------------------- torch

    def tensors(self) -> tuple[torch.Tensor, torch.Tensor]:
        """obs (N, O) float32 and act (N, D) float32 / (N,) int64 torch tensors (sharing memory)."""
        if self._tensors is None:
            self._tensors = (torch.from_numpy(self.obs), torch.from_numpy(self.act))
        return self._tensors

    def sample_batch(self, batch_size: int, generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """A minibatch drawn uniformly with replacement: obs (B, O), act (B, D) or (B,).

        Deterministic given the state of ``generator`` (``torch.randint`` draws the
        rows); ``None`` uses torch's global generator (``torch.manual_seed``).
        """
        if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)) or batch_size < 1:
            raise ValueError(f"batch_size must be an integer >= 1, got {batch_size!r}")
        if generator is not None and not isinstance(generator, torch.Generator):
            raise TypeError(f"generator must be a torch.Generator (e.g. torch.Generator().manual_seed(0)), got {type(generator).__name__}")
        if len(self) == 0:
            raise ValueError("cannot sample a batch from an empty dataset")
        obs, act = self.tensors()
        idx = torch.randint(0, len(self), (int(batch_size),), generator=generator)
        return obs[idx], act[idx]

    # ---------------------------------------------------------------- combine

    def subset(self, episode_indices: Sequence[int] | np.ndarray) -> Dataset:
        """A new dataset with the given episodes, in the given order (repeats allowed)."""
        idx = np.asarray(episode_indices)
        if idx.ndim != 1 or not (np.issubdtype(idx.dtype, np.integer) or idx.size == 0):
            raise ValueError(f"episode_indices must be a 1-d sequence of integers, got {idx.dtype} of shape {idx.shape}")
        idx = idx.astype(np.int64)
        e = self.n_episodes
        if idx.size and (idx.min() < -e or idx.max() >= e):
            raise IndexError(f"episode indices must lie in [{-e}, {e}), got {idx.min()}..{idx.max()}")
        idx %= max(e, 1)
        starts, ends = self.episode_starts(), self.episode_ends
        rows = np.concatenate([np.arange(starts[i], ends[i]) for i in idx]) if idx.size else np.zeros(0, np.int64)
        md = dict(self.metadata)
        for key in EPISODE_KEYS:
            md[key] = [self.metadata[key][i] for i in idx]
        return Dataset(self.obs[rows], self.act[rows], np.cumsum(self.episode_lengths()[idx]).astype(np.int64), md)

    def concat(self, other: Dataset) -> Dataset:
        """This dataset's episodes followed by ``other``'s (DAgger's aggregation D <- D ∪ D_i).

        Both must come from the same env with the same observation and action
        shapes. Shared metadata is kept where equal; ``demonstrators`` becomes
        ``"A + B"`` and ``seed`` / ``demonstrator_weights`` None where they differ.
        """
        if not isinstance(other, Dataset):
            raise TypeError(f"can only concat a Dataset, got {type(other).__name__}")
        if other.env_id != self.env_id:
            raise ValueError(f"cannot concat datasets of different envs: {self.env_id} and {other.env_id}")
        if self.obs.shape[1:] != other.obs.shape[1:] or self.act.shape[1:] != other.act.shape[1:] or self.act.dtype != other.act.dtype:
            raise ValueError(
                f"cannot concat datasets with different shapes: obs {self.obs.shape[1:]} vs {other.obs.shape[1:]}, "
                f"act {self.act.dtype}{self.act.shape[1:]} vs {other.act.dtype}{other.act.shape[1:]}"
            )
        md: dict[str, Any] = dict(self.metadata)
        for key in ("demonstrator_weights", "seed"):
            if self.metadata.get(key) != other.metadata.get(key):
                md[key] = None
        a, b = self.metadata.get("demonstrators"), other.metadata.get("demonstrators")
        md["demonstrators"] = a if a == b else f"{a} + {b}"
        md["created"] = datetime.now(timezone.utc).isoformat(timespec="seconds")
        for key in EPISODE_KEYS:
            md[key] = self.metadata[key] + other.metadata[key]
        ends = np.concatenate([self.episode_ends, other.episode_ends + len(self)]).astype(np.int64)
        return Dataset(np.concatenate([self.obs, other.obs]), np.concatenate([self.act, other.act]), ends, md)

    @classmethod
    def from_trajectories(
        cls,
        trajectories: Sequence[Trajectory],
        env_id: str,
        demonstrators: Demonstrators | None = None,
        seed: int | None = None,
        **metadata: Any,
    ) -> Dataset:
        """Flatten trajectories into a dataset; per-episode metadata comes from each trajectory."""
        if len(trajectories) == 0:
            raise ValueError("from_trajectories needs at least one trajectory")
        md: dict[str, Any] = {
            "env_id": resolve_env_id(env_id),
            "demonstrators": demonstrators.describe() if demonstrators is not None else None,
            "demonstrator_weights": dict(demonstrators.weights) if demonstrators is not None else None,
            "seed": seed,
            "episode_seeds": [t.seed for t in trajectories],
            "styles": [t.style for t in trajectories],
            "modes": [t.mode for t in trajectories],
            "successes": [t.success for t in trajectories],
            "end_reasons": [t.end_reason for t in trajectories],
            **metadata,
        }
        ends = np.cumsum([len(t) for t in trajectories]).astype(np.int64)
        return cls(
            np.concatenate([t.obs for t in trajectories]).astype(np.float32, copy=False),
            np.concatenate([t.act for t in trajectories]),
            ends,
            md,
        )

    # ---------------------------------------------------------------- Minari

    def to_minari(self, dataset_id: str, *, data_format: str = "hdf5", author: str | None = None,
                  description: str | None = None) -> Any:
        """Write this dataset as a Minari dataset ``dataset_id`` (e.g. ``"course_il/obstacleavoid/many-v0"``)
        in Minari's local store (``$MINARI_DATASETS_PATH``, default ``~/.minari/datasets``); returns the
        ``minari.MinariDataset``.

        Minari stores what happened: every episode's observations including the last one, its rewards and its
        termination and truncation flags, none of which a :class:`Dataset` keeps. Each episode is therefore
        replayed from its seed (``metadata["episode_seeds"]``) with its actions, and every replayed observation
        must match the stored one; a dataset of labels rather than driven actions (DAgger's aggregate) or
        without seeds cannot be converted and raises :class:`DatasetError` saying so. The env spec goes with it,
        so ``minari.load_dataset(id).recover_environment()`` makes the env again, and this dataset's metadata
        goes into the Minari metadata, so :meth:`from_minari` gives it back unchanged. Needs the ``minari``
        extra (``pip install 'course_il[minari]'``).
        """
        return _to_minari(self, dataset_id, data_format=data_format, author=author, description=description)

    @classmethod
    def from_minari(cls, dataset: Any, env_id: str | None = None) -> Dataset:
        """A :class:`Dataset` from a Minari dataset: a ``minari.MinariDataset`` or the id of a local one.

        It must be a dataset of one of the kit's envs (its env spec says which, or ``env_id`` does when it has
        none) with that env's observation and action spaces. A dataset written by :meth:`to_minari` comes back
        with its metadata; one written by Minari's own ``DataCollector`` around a kit env gets its per-episode
        ``modes``, ``successes`` and ``end_reasons`` by replaying each episode from its recorded seed
        (``style`` stays None: Minari does not know who drove). Raises :class:`DatasetError` naming what is
        wrong (another env, other spaces, a missing field) and what to do.
        """
        return _from_minari(cls, dataset, env_id)

    # ---------------------------------------------------------------- files

    def save(self, path: str | os.PathLike) -> Path:
        """Write the dataset to ``path`` (a ``.npz`` file), atomically: a reader never
        sees a half-written file, and an interrupted save leaves the old file intact."""
        path = Path(path)
        if path.suffix != ".npz":
            raise ValueError(f"dataset files end in .npz, got {str(path)!r}")
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = np.frombuffer(json.dumps(self.metadata).encode("utf-8"), dtype=np.uint8)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        try:
            with open(tmp, "wb") as f:
                np.savez_compressed(f, obs=self.obs, act=self.act, episode_ends=self.episode_ends, metadata=meta)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike, env_id: str | None = None) -> Dataset:
        """Read a dataset written by :meth:`save`.

        With ``env_id`` (full id or short name) the dataset must be for that env.
        Raises :class:`DatasetError` naming the file and the problem if the file is
        truncated or corrupt, not a dataset, of another schema version, or for
        another env; ``FileNotFoundError`` if it does not exist.
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"no dataset file {str(path)!r}: collect one with `course-il collect ENV --out {path}`")
        recollect = "collect it again with `course-il collect`"
        if path.stat().st_size == 0:
            raise DatasetError(f"{path} is empty (an interrupted write or copy?); {recollect}")
        try:
            # our own handle: np.load(path) leaks its file when the archive is broken
            with open(path, "rb") as f:
                npz = np.load(f, allow_pickle=False)
                if not isinstance(npz, np.lib.npyio.NpzFile):
                    raise DatasetError(f"{path} is a single .npy array, not a course_il dataset (an .npz with {', '.join(_ARRAYS)})")
                missing = [k for k in _ARRAYS if k not in npz.files]
                if missing:
                    raise DatasetError(
                        f"{path} is not a course_il dataset: it has no {', '.join(missing)} "
                        f"(found {', '.join(npz.files) or 'nothing'}; expected {', '.join(_ARRAYS)})"
                    )
                arrays = {k: npz[k] for k in _ARRAYS}
        except DatasetError:
            raise
        except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as exc:
            with open(path, "rb") as f:
                head = f.read(4)
            if head == b"PK\x03\x04":  # a zip archive, but unreadable
                raise DatasetError(
                    f"{path} is truncated or corrupt ({type(exc).__name__}: {exc}); an interrupted copy or download? {recollect}"
                ) from exc
            raise DatasetError(f"{path} is not a course_il dataset (not an .npz archive: {type(exc).__name__}: {exc})") from exc
        except Exception as exc:  # zlib errors and the like inside a damaged archive member
            raise DatasetError(f"{path} is corrupt ({type(exc).__name__}: {exc}); {recollect}") from exc

        raw = arrays["metadata"]
        try:
            metadata = json.loads(raw.tobytes().decode("utf-8")) if raw.dtype == np.uint8 else None
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise DatasetError(f"{path} is corrupt: its metadata is not valid JSON ({exc}); {recollect}") from exc
        if not isinstance(metadata, dict):
            raise DatasetError(f"{path} is not a course_il dataset: its metadata is not a JSON object")
        version = metadata.get("schema_version")
        if version != SCHEMA_VERSION:
            raise DatasetError(
                f"{path} uses dataset schema version {version!r}, but course_il {_version()} reads version "
                f"{SCHEMA_VERSION}: {recollect}, or use the course_il version that wrote it "
                f"({metadata.get('course_il_version', 'unknown')})"
            )
        if env_id is not None:
            wanted = resolve_env_id(env_id)
            if metadata.get("env_id") != wanted:
                raise DatasetError(
                    f"{path} holds demonstrations for {metadata.get('env_id')!r}, not {wanted!r}: "
                    f"collect some with `course-il collect {wanted.split('/')[-1].removesuffix('-v0')} --out FILE.npz`"
                )
        try:
            return cls(arrays["obs"], arrays["act"], arrays["episode_ends"], metadata)
        except ValueError as exc:
            raise DatasetError(f"{path} is corrupt: {exc}; {recollect}") from exc


# -------------------------------------------------------------------- collection


def resolve_demonstrators(env_id: str, demonstrators: Demonstrators | str | dict[str, float]) -> Demonstrators:
    """A :class:`Demonstrators` for ``env_id`` from a mix name of the env's ``MIXES``
    (``"one"``, ``"many"``), a style spec (``"left"``, ``"left,right"``,
    ``"left:0.7,right:0.3"``), a ``{style: weight}`` dict, or a ``Demonstrators``.
    Every style must be one of the env's expert styles."""
    from course_il.experts import mixes, styles

    env_id = resolve_env_id(env_id)
    if isinstance(demonstrators, str):
        named = mixes(env_id)
        demos = named[demonstrators.strip()] if demonstrators.strip() in named else Demonstrators.parse(demonstrators)
    elif isinstance(demonstrators, dict):
        demos = Demonstrators(dict(demonstrators))
    elif isinstance(demonstrators, Demonstrators):
        demos = demonstrators
    else:
        raise TypeError(f"demonstrators must be a Demonstrators, a mix name or a style spec, got {type(demonstrators).__name__}")
    known = styles(env_id)
    unknown = [s for s in demos.styles if s not in known]
    if unknown:
        raise ValueError(
            f"{env_id} has no demonstrator style {', '.join(map(repr, unknown))}: styles are {', '.join(known)}; "
            f"mixes are {', '.join(mixes(env_id))}"
        )
    return demos


def _show_progress(progress: bool | None) -> bool:
    if progress is None:
        return sys.stderr.isatty()
    return bool(progress)


def collect_trajectories(
    env_id: str,
    demonstrators: Demonstrators | str | dict[str, float],
    n_episodes: int,
    seed: int = 0,
    progress: bool | None = None,
    only_success: bool = False,
    max_attempts: int | None = None,
) -> list[Trajectory]:
    """Expert rollouts: episode ``i`` draws a style from the mixture (an rng seeded
    with ``seed``) and runs from env seed ``episode_seed(seed, i)``.

    With ``only_success`` failed episodes are dropped and collection goes on until
    ``n_episodes`` succeeded (at most ``max_attempts`` episodes, default
    ``2 * n_episodes + 10``, else a RuntimeError). ``progress=None`` shows a tqdm
    bar only when stderr is a terminal.
    """
    import gymnasium as gym
    from tqdm import tqdm  # not tqdm.auto: that warns on stderr in a kernel without ipywidgets

    from course_il.experts import make_expert

    if isinstance(n_episodes, bool) or not isinstance(n_episodes, (int, np.integer)) or n_episodes < 1:
        raise ValueError(f"n_episodes must be an integer >= 1, got {n_episodes!r}")
    env_id = resolve_env_id(env_id)
    demos = resolve_demonstrators(env_id, demonstrators)
    episode_seed(seed, 0)  # validates seed
    max_attempts = max_attempts or (2 * n_episodes + 10 if only_success else n_episodes)

    env = gym.make(env_id)
    experts = {style: make_expert(env, style) for style in demos.styles}
    rng = np.random.default_rng(seed)
    trajectories: list[Trajectory] = []
    with tqdm(total=n_episodes, desc=f"demos {env_id}", unit="ep", disable=not _show_progress(progress), leave=False) as bar:
        for i in range(max_attempts):
            if len(trajectories) == n_episodes:
                break
            style = demos.draw(rng)
            traj = rollout(env, experts[style], episode_seed(seed, i), style=style)
            if only_success and not traj.success:
                continue
            trajectories.append(traj)
            bar.update(1)
    env.close()
    if len(trajectories) < n_episodes:
        raise RuntimeError(
            f"only {len(trajectories)} of {max_attempts} expert episodes of {env_id} with {demos.describe()} "
            f"succeeded, {n_episodes} were asked for; the expert is failing, check it with `course-il show`"
        )
    return trajectories


def collect_demos(
    env_id: str,
    demonstrators: Demonstrators | str | dict[str, float],
    n_episodes: int,
    seed: int = 0,
    progress: bool | None = None,
    only_success: bool = False,
) -> Dataset:
    """A dataset of ``n_episodes`` expert episodes (see :func:`collect_trajectories`).

    ``demonstrators``: a mix name (``"one"``, ``"many"``), a style spec
    (``"left"``, ``"left:0.7,right:0.3"``), a dict or a ``Demonstrators``.
    Same arguments, same dataset (apart from ``metadata["created"]``).
    """
    env_id = resolve_env_id(env_id)
    demos = resolve_demonstrators(env_id, demonstrators)
    trajectories = collect_trajectories(env_id, demos, n_episodes, seed, progress, only_success)
    return Dataset.from_trajectories(trajectories, env_id, demos, seed, only_success=only_success)



# -------------------------------------------------------------------- Minari (the optional extra)

MINARI_HINT = "install the minari extra: pip install 'course_il[minari]' (or: pip install 'minari[hdf5]')"


def _import_minari() -> Any:
    try:
        import minari
    except ImportError as exc:
        raise ImportError(f"Minari datasets need the minari package, which is not installed: {MINARI_HINT}") from exc
    return minari


def _replay(env: Any, seed: int, act: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
    """Replay ``act`` (T, ...) from ``env.reset(seed=seed)``: observations (T+1, O), rewards (T,),
    terminations (T,), truncations (T,) and the last info."""
    obs, info = env.reset(seed=int(seed))
    observations, rewards, terms, truncs = [np.asarray(obs, dtype=np.float32)], [], [], []
    for t, a in enumerate(act):
        obs, reward, terminated, truncated, info = env.step(a)
        observations.append(np.asarray(obs, dtype=np.float32))
        rewards.append(float(reward))
        terms.append(bool(terminated))
        truncs.append(bool(truncated))
        if (terminated or truncated) and t < len(act) - 1:
            break  # the episode ended before its actions did: the caller sees the short replay
    return np.stack(observations), np.asarray(rewards), np.asarray(terms), np.asarray(truncs), info


def _to_minari(ds: Dataset, dataset_id: str, *, data_format: str, author: str | None, description: str | None) -> Any:
    minari = _import_minari()
    import gymnasium as gym
    from minari.data_collector.episode_buffer import EpisodeBuffer

    if not isinstance(dataset_id, str) or not dataset_id.strip():
        raise ValueError(f"a Minari dataset id is a string such as 'course_il/obstacleavoid/many-v0', got {dataset_id!r}")
    if ds.n_episodes == 0:
        raise DatasetError("cannot write an empty dataset to Minari: it has no episodes")
    if dataset_id in minari.list_local_datasets():
        raise DatasetError(
            f"a Minari dataset {dataset_id!r} already exists (Minari never overwrites one): pick another name or "
            f"version (e.g. ...-v1), or delete it with `minari delete {dataset_id}`"
        )
    env = gym.make(ds.env_id)
    buffers = []
    try:
        for i in range(ds.n_episodes):
            seed = ds.metadata["episode_seeds"][i]
            if seed is None:
                raise DatasetError(
                    f"episode {i} of this {ds.env_id} dataset has no seed, so it cannot be replayed to recover what "
                    f"Minari stores and a Dataset does not (the last observation, the rewards, the end flags): "
                    f"convert datasets of driven episodes (collect_demos, the teleop widget), not aggregated labels"
                )
            obs, act = ds.episode(i)
            observations, rewards, terms, truncs, _ = _replay(env, seed, act)
            n = min(len(obs), len(observations) - 1)
            bad = np.nonzero(~np.all(np.isclose(observations[:n], obs[:n], atol=1e-5), axis=1))[0]
            if len(observations) - 1 != len(obs) or bad.size:
                step = int(bad[0]) if bad.size else n
                raise DatasetError(
                    f"episode {i} (seed {seed}) of this {ds.env_id} dataset does not replay: from step {step} the env "
                    f"gives other observations than the dataset holds, so its actions are not the ones that were "
                    f"driven (DAgger's labels?) or it was recorded in another variant of the env (options, map); "
                    f"Minari stores driven episodes: convert the dataset the rollouts were collected into"
                )
            buffers.append(EpisodeBuffer(id=i, seed=int(seed), observations=observations, actions=act,
                                         rewards=rewards, terminations=terms, truncations=truncs))
    finally:
        env.close()
    import warnings

    try:
        with warnings.catch_warnings():  # Minari warns of every metadata field left empty (author's email, ...)
            warnings.filterwarnings("ignore", category=UserWarning, module=r"minari\.")
            mds = minari.create_dataset_from_buffers(
                dataset_id, buffers, env=ds.env_id,
                algorithm_name=str(ds.metadata.get("demonstrators") or "course_il"),
                author=author, description=description or f"course_il demonstrations: {ds.summary()}",
                data_format=data_format, requirements=[f"course_il=={_version()}"],
            )
    except ImportError as exc:
        raise ImportError(f"Minari's {data_format} storage is missing a package ({exc}): {MINARI_HINT}") from exc
    mds.storage.update_metadata({"course_il_metadata": json.dumps(ds.metadata)})
    return mds


def _from_minari(cls: type[Dataset], dataset: Any, env_id: str | None) -> Dataset:
    minari = _import_minari()
    import gymnasium as gym

    from course_il.envs import ENV_IDS

    if isinstance(dataset, str):
        if dataset not in minari.list_local_datasets():
            raise DatasetError(
                f"no local Minari dataset {dataset!r} (in {os.environ.get('MINARI_DATASETS_PATH', '~/.minari/datasets')}): "
                f"write one with `course-il collect ENV --format minari --out {dataset}`, list them with "
                f"`minari list local`, or fetch a remote one with minari.download_dataset"
            )
        dataset = minari.load_dataset(dataset)
    if not isinstance(dataset, minari.MinariDataset):
        raise TypeError(f"from_minari takes a minari.MinariDataset or a local dataset id, got {type(dataset).__name__}")
    name = dataset.spec.dataset_id
    spec = dataset.env_spec
    wanted = resolve_env_id(env_id) if env_id is not None else None
    if spec is None and wanted is None:
        raise DatasetError(
            f"Minari dataset {name!r} has no env spec (the field that says which env recorded it): "
            f"pass the env, e.g. Dataset.from_minari({name!r}, env_id='ObstacleAvoid')"
        )
    found = spec.id if spec is not None else wanted
    if wanted is not None and found != wanted:
        raise DatasetError(f"Minari dataset {name!r} was recorded in {found!r}, not {wanted!r}: load it without env_id, "
                           f"or pick a dataset of {wanted}")
    if found not in ENV_IDS:
        raise DatasetError(f"Minari dataset {name!r} was recorded in {found!r}, which is not one of the kit's envs "
                           f"({', '.join(ENV_IDS)}): the kit trains and evaluates only in its own envs")
    env = gym.make(found)
    try:
        for what, got, expected in (("observation", dataset.observation_space, env.observation_space),
                                    ("action", dataset.action_space, env.action_space)):
            if type(got) is not type(expected) or got.shape != expected.shape:
                kind = {gym.spaces.Box: "continuous", gym.spaces.Discrete: "discrete"}
                raise DatasetError(
                    f"Minari dataset {name!r} holds {kind.get(type(got), type(got).__name__)} {what}s {got}, but "
                    f"{found} takes {kind.get(type(expected), type(expected).__name__)} {what}s {expected}: "
                    f"it was not recorded in this env; record one with minari.DataCollector(gym.make({found!r}))"
                )
        episodes = list(dataset.iterate_episodes())
        if not episodes:
            raise DatasetError(f"Minari dataset {name!r} has no episodes")
        seeds = [m.get("seed") for m in dataset.storage.get_episode_metadata(range(dataset.total_episodes))]
        obs_list, act_list, lengths = [], [], []
        for k, ep in enumerate(episodes):
            o, a = ep.observations, ep.actions
            if not isinstance(o, np.ndarray) or not isinstance(a, np.ndarray):
                raise DatasetError(f"episode {k} of Minari dataset {name!r} has no observations or actions array")
            if len(o) != len(a) + 1:
                raise DatasetError(f"episode {k} of Minari dataset {name!r} has {len(o)} observations for {len(a)} "
                                   f"actions: Minari keeps T+1 (the last one too); was it written by hand?")
            obs_list.append(np.asarray(o[:-1], dtype=np.float32))
            act_list.append(np.asarray(a, dtype=np.int64 if isinstance(env.action_space, gym.spaces.Discrete)
                                       else np.float32))
            lengths.append(len(a))
        stored = dataset.storage.metadata.get("course_il_metadata")
        if stored is not None:
            md = json.loads(stored)
            if md.get("env_id") != found or len(md.get("episode_seeds", [])) != len(episodes):
                raise DatasetError(f"Minari dataset {name!r} carries course_il metadata of another dataset "
                                   f"({md.get('env_id')}, {len(md.get('episode_seeds', []))} episodes); write it "
                                   f"again with Dataset.to_minari")
        else:
            modes, successes, reasons = [], [], []
            for s, a in zip(seeds, act_list):
                info = _replay(env, s, a)[4] if s is not None else {}
                modes.append(info.get("mode"))
                successes.append(None if s is None else bool(info.get("success")))
                reasons.append(info.get("end_reason"))
            md = {"env_id": found, "demonstrators": dataset.storage.metadata.get("algorithm_name") or f"minari:{name}",
                  "episode_seeds": [None if s is None else int(s) for s in seeds], "styles": [None] * len(episodes),
                  "modes": modes, "successes": successes, "end_reasons": reasons}
        md["minari_dataset_id"] = name
    finally:
        env.close()
    return cls(np.concatenate(obs_list), np.concatenate(act_list), np.cumsum(lengths).astype(np.int64), md)


__all__ = [
    "EPISODE_KEYS",
    "SCHEMA_VERSION",
    "Dataset",
    "DatasetError",
    "MINARI_HINT",
    "collect_demos",
    "collect_trajectories",
    "resolve_demonstrators",
]
