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


__all__ = [
    "EPISODE_KEYS",
    "SCHEMA_VERSION",
    "Dataset",
    "DatasetError",
    "collect_demos",
    "collect_trajectories",
    "resolve_demonstrators",
]
