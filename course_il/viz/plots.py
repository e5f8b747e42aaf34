"""Trajectories over an environment's map, coloured by the way they went."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from course_il.rollout import Trajectory, env_modes, resolve_env_id

# Okabe-Ito: distinguishable with the common colour-vision deficiencies and in grey print
PALETTE = ("#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00", "#F0E442", "#000000")
# One colour, one meaning, in every env and figure. Modes (which way): left blue, right orange,
# neither (mixed, patient) purple, none grey. How an episode ended uses other colours only:
# success green, a crash dark red, running out of time brown, off the road black, between lanes gold.
MODE_COLORS = {"left": "#0072B2", "right": "#E69F00", "mixed": "#CC79A7", "patient": "#CC79A7", "none": "#7F7F7F"}
END_COLORS = {"success": "#009E73", "goal": "#009E73", "completed": "#009E73",
              "failure": "#A50026", "collision": "#A50026", "lava": "#A50026",
              "time_limit": "#8C564B", "stalled": "#8C564B", "off_road": "#000000", "between_lanes": "#B8860B"}
# colours for end reasons without a fixed one: none of them is a mode's colour
END_PALETTE = ("#5C3317", "#808000", "#2F4F4F", "#8C564B", "#B8860B", "#000000")
_FIXED = {**MODE_COLORS, **END_COLORS}
_COLOR_BY = ("mode", "style", "success", "end_reason", None)


def _key(traj: Trajectory, color_by: str | None) -> str:
    if color_by == "mode":
        return str(traj.mode)
    if color_by == "style":
        return str(traj.style)
    if color_by == "success":
        return "success" if traj.success else "failure"
    if color_by == "end_reason":
        return str(traj.end_reason)
    return "trajectories"


def _semantic_color(key: str) -> str | None:
    if key in _FIXED:
        return _FIXED[key]
    words = key.lower().replace("-", "_").split("_")
    for word in ("left", "right"):
        if word in words:
            return MODE_COLORS[word]
    return None


def color_map(keys: Sequence[str], order: Sequence[str] = (), palette: Sequence[str] = PALETTE) -> dict[str, str]:
    """A colour per distinct key, listed in ``order`` (e.g. the env's ``MODES``) first.

    Names with a meaning keep their colour everywhere (``left``/``*_left`` blue,
    ``right``/``*_right`` orange, ``mixed`` purple, ``none`` grey) unless two
    keys would share it; the others take the remaining palette colours by their
    place in ``order``, so a mode has the same colour in every figure of an env.
    ``palette`` is where those come from (``END_PALETTE`` for end reasons, so
    that an end reason never takes a mode's colour).
    """
    present = set(keys)
    slots = list(dict.fromkeys(order)) + sorted(k for k in present if k not in order)
    assigned: dict[str, str] = {}
    # exact names first, so "left" keeps blue even if "overtake_left" also exists
    for exact in (True, False):
        for k in slots:
            c = _FIXED.get(k) if exact else _semantic_color(k)
            if k not in assigned and c is not None and c not in assigned.values():
                assigned[k] = c
    free = [c for c in palette if c not in assigned.values()] or list(palette)
    i = 0
    for k in slots:
        if k not in assigned:
            assigned[k] = free[i % len(free)]
            i += 1
    return {k: assigned[k] for k in slots if k in present}


def draw_map(env: gym.Env, ax: Any) -> Any:
    """``env.unwrapped.draw(ax)``, with the seams between its filled shapes closed; returns ``ax``.

    A map draws its walls as several edgeless shapes side by side (ObstacleAvoid: the end wall
    as a rectangle up to x = 0, the side walls as a band from x = 0). Antialiasing paints each
    shape's boundary pixels half covered, so two shapes that meet leave a thin light line where
    they meet. Stroking each opaque, edgeless, unhatched shape with its own colour (0.6 pt)
    covers those pixels; shapes with transparency or hatching are left as drawn.
    """
    from matplotlib.colors import to_rgba_array

    before = {id(a) for a in [*ax.patches, *ax.collections]}
    env.unwrapped.draw(ax)
    for artist in [a for a in [*ax.patches, *ax.collections] if id(a) not in before]:  # the map's own shapes
        if artist.get_hatch() or not hasattr(artist, "get_facecolor"):
            continue
        faces = to_rgba_array(artist.get_facecolor())
        filled = getattr(artist, "get_fill", lambda: True)() and len(faces) > 0
        opaque = np.all(faces[:, 3] == 1.0) and artist.get_alpha() in (None, 1.0)
        if filled and opaque and np.all(np.atleast_1d(artist.get_linewidth()) == 0):
            artist.set_edgecolor(faces if len(faces) > 1 else faces[0])
            artist.set_linewidth(0.6)
    return ax


def map_aspect(env: gym.Env) -> tuple[float, bool]:
    """Width / height of the env's map as ``env.unwrapped.draw`` lays it out,
    and whether ``draw`` fixed the aspect (drawn to scale) or left it free.
    For choosing figure layouts: wide maps stack their panels."""
    from matplotlib.figure import Figure

    ax = Figure().subplots()
    env.unwrapped.draw(ax)
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    return abs(x1 - x0) / max(abs(y1 - y0), 1e-9), ax.get_aspect() != "auto"


def plot_trajectories(
    env: gym.Env | str,
    trajectories: Sequence[Trajectory],
    ax: Any = None,
    color_by: str | None = "mode",
    title: str | None = None,
    alpha: float = 0.55,
    linewidth: float = 1.2,
    jitter: float = 0.0,
    legend: bool | str = True,
    seed: int = 0,
) -> Any:
    """Draw the env's static layout and each trajectory's ``agent_pos`` (T+1, 2) on top.

    ``color_by``: ``"mode"`` (default), ``"style"``, ``"success"``, ``"end_reason"`` or None. The
    legend gives each colour's episode count; a black ``x`` marks where a failed
    episode ended, a dot where episodes started. Labels the map draws (GridWorld's
    S and G) stay on top of the paths. ``jitter`` (world units)
    shifts each path by a small random offset, seeded by ``seed``, so that
    identical paths on a grid stay countable. ``legend="outside"`` puts the
    legend to the right of the axis, ``legend="below"`` in a row under it (for
    wide, flat maps, where it would cover the goal). Returns the axis.
    """
    if color_by not in _COLOR_BY:
        raise ValueError(f"color_by must be one of {', '.join(map(repr, _COLOR_BY))}, got {color_by!r}")
    made = isinstance(env, str)
    if made:
        env = gym.make(resolve_env_id(env))
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(6, 4.5))
    draw_map(env, ax)

    keys = [_key(t, color_by) for t in trajectories]
    if color_by == "end_reason":
        order: Sequence[str] = getattr(env.unwrapped, "END_REASONS", ())
    else:
        order = env_modes(env) if color_by == "mode" else ("success", "failure") if color_by == "success" else ()
    colors = color_map(keys, order, END_PALETTE if color_by in ("end_reason", "success") else PALETTE)
    rng = np.random.default_rng(seed)
    for traj, key in zip(trajectories, keys):
        pos = np.asarray(traj.agent_pos, dtype=np.float64)
        if jitter:
            pos = pos + rng.uniform(-jitter, jitter, size=2)
        ax.plot(pos[:, 0], pos[:, 1], color=colors[key], alpha=alpha, lw=linewidth, solid_capstyle="round", zorder=3)
        if not traj.success:
            ax.plot(pos[-1, 0], pos[-1, 1], marker="x", color="black", ms=6, mew=1.5, zorder=5)
    if trajectories:
        starts = np.stack([np.asarray(t.agent_pos[0]) for t in trajectories])
        ax.scatter(starts[:, 0], starts[:, 1], s=12, color="black", zorder=4)
    for text in ax.texts:  # the map's own labels (S, G) above the paths, on a light halo
        import matplotlib.patheffects as pe

        text.set_zorder(6)
        text.set_path_effects([pe.withStroke(linewidth=3, foreground="white")])

    if legend and trajectories:
        from matplotlib.lines import Line2D

        counts = Counter(keys)
        handles = [Line2D([], [], color=c, lw=2.5, label=f"{k} ({counts[k]})") for k, c in colors.items()]
        n_fail = sum(not t.success for t in trajectories)
        if n_fail and color_by not in ("success", "end_reason"):  # there the colours already say it
            handles.append(Line2D([], [], color="black", marker="x", ls="", mew=1.5, label=f"failed ({n_fail})"))
        if legend == "outside":
            ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9, frameon=False)
        elif legend == "below":  # wide maps: a row under the axis, clear of the goal
            below_axis(ax, handles)
        else:
            ax.legend(handles=handles, loc="best", fontsize=9, framealpha=0.85)
    if title:
        ax.set_title(title, fontsize=10)
    if made:
        env.close()
    return ax


def below_axis(ax: Any, handles: Sequence[Any], fontsize: float = 10) -> Any:
    """A one-row legend under the axis, below its x label (offset in points, not in axis heights,
    so it clears the label on a flat map as on a tall one)."""
    return ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=len(handles),
                     fontsize=fontsize, frameon=False, borderaxespad=3.6, handlelength=2.2)


def figure_for(env: gym.Env | str, rows: int = 1, width: float = 10.0, extra: float = 0.9):
    """``(fig, axes)`` of ``rows`` map panels stacked, sized to the map's aspect (no empty bands).

    ``extra`` is the height in inches each panel adds for its title, labels and legend.
    """
    import matplotlib.pyplot as plt

    made = isinstance(env, str)
    env = gym.make(resolve_env_id(env)) if made else env
    aspect, fixed = map_aspect(env)
    if made:
        env.close()
    panel = width / aspect if fixed else 2.2
    fig, axes = plt.subplots(rows, 1, figsize=(width, rows * (panel + extra)), layout="constrained", squeeze=False)
    return fig, axes[:, 0] if rows > 1 else axes[0, 0]


__all__ = ["END_COLORS", "END_PALETTE", "MODE_COLORS", "PALETTE", "below_axis", "color_map", "draw_map", "figure_for",
           "map_aspect", "plot_trajectories"]
