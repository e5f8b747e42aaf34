"""Rendered frames of an episode, written as GIF or PNG with Pillow."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from course_il.rollout import Trajectory, resolve_env_id, rollout


def _check_frame(frame: Any, what: str) -> np.ndarray:
    f = np.asarray(frame)
    if f.ndim != 3 or f.shape[2] not in (3, 4) or f.dtype != np.uint8:
        raise ValueError(f"{what} must be an (H, W, 3) uint8 image, got {f.dtype} of shape {f.shape}")
    return f


def frames_of(env: gym.Env | str, agent: Any, seed: int, max_steps: int | None = None) -> list[np.ndarray]:
    """The frames of one episode of ``agent`` from ``env.reset(seed=seed)``:
    T+1 images (H, W, 3) uint8, after the reset and after each step.

    ``env``: an env made with ``render_mode="rgb_array"``, or an id / short name
    (then made and closed here).
    """
    if isinstance(env, str):
        made = gym.make(resolve_env_id(env), render_mode="rgb_array")
        try:
            return rollout(made, agent, seed, max_steps=max_steps, render=True).frames or []
        finally:
            made.close()
    return rollout(env, agent, seed, max_steps=max_steps, render=True).frames or []


def save_gif(frames: Sequence[np.ndarray], path: str | os.PathLike, fps: float = 20.0, every: int = 1) -> Path:
    """Write ``frames`` ((H, W, 3) uint8 each) as a looping GIF at ``fps`` frames
    per second, keeping every ``every``-th frame (and always the last).

    GIF frame times are multiples of 10 ms and viewers slow down anything
    under 20 ms, so ``fps`` must lie in (0, 50].
    """
    from PIL import Image

    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise ValueError(f"save_gif writes .gif files, got {str(path)!r}")
    if not 0 < fps <= 50:
        raise ValueError(f"fps must be in (0, 50] (GIF viewers cannot show faster), got {fps!r}")
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise ValueError(f"every must be an integer >= 1, got {every!r}")
    if len(frames) == 0:
        raise ValueError("save_gif needs at least one frame")
    keep = list(range(0, len(frames), every))
    if keep[-1] != len(frames) - 1:
        keep.append(len(frames) - 1)  # the end of the episode is what one wants to see
    images = [Image.fromarray(_check_frame(frames[i], f"frame {i}")[..., :3]) for i in keep]
    path.parent.mkdir(parents=True, exist_ok=True)
    duration = max(20, int(round(1000 / fps / 10)) * 10)
    images[0].save(path, save_all=True, append_images=images[1:], duration=duration, loop=0, optimize=False)
    return path


def save_png(frame: np.ndarray, path: str | os.PathLike) -> Path:
    """Write one (H, W, 3) uint8 image as PNG."""
    from PIL import Image

    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ValueError(f"save_png writes .png files, got {str(path)!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(_check_frame(frame, "frame")).save(path)
    return path


def rollout_gif(env: gym.Env | str, agent: Any, seed: int, path: str | os.PathLike, *, fps: float = 20.0,
                every: int = 1, **make_kwargs: Any) -> tuple[Path, Trajectory]:
    """A GIF of one episode of ``agent`` from ``env.reset(seed=seed)``: (its path, the trajectory, with its
    ``frames`` (T+1 images) and ``final_info``).

    ``env``: an env made with ``render_mode="rgb_array"``, or an id / short name (then made here with
    ``make_kwargs``, e.g. ``obs_type="keypoints"``, and closed). ``fps`` and ``every`` as in :func:`save_gif`.
    """
    made = gym.make(resolve_env_id(env), render_mode="rgb_array", **make_kwargs) if isinstance(env, str) else None
    try:
        traj = rollout(env if made is None else made, agent, seed, render=True)
    finally:
        if made is not None:
            made.close()
    return save_gif(traj.frames, path, fps=fps, every=every), traj


__all__ = ["frames_of", "rollout_gif", "save_gif", "save_png"]
