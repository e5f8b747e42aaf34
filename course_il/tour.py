"""The expert tour: every environment, every demonstrator mix, what the experts do.

For each env and each mix of its ``MIXES`` (``one`` = one demonstrator,
``many`` = several, drawn per episode, ...) it rolls out seeded expert
episodes and reports success rate, mean length and how many episodes went
each way; one figure per env (``tour_<EnvName>.png``) shows the map with the
trajectories of each mix in its own panel, coloured by mode. This is the
first section of ``course-il reproduce``; ``python -m course_il.tour`` runs it
alone.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym

from course_il import fast_mode
from course_il.data import collect_trajectories
from course_il.evaluate import format_table, summarize
from course_il.rollout import env_modes, resolve_env_id
from course_il.viz.plots import map_aspect

N_EPISODES = 100  # per env and mix; the 95 % interval of a 100 % rate is then [96.3, 100]
N_EPISODES_FAST = 20
MAX_PLOTTED = 40  # per panel: more lines only blur the figure

TABLE_COLUMNS = [
    ("env", "env"),
    ("demonstrators", "demonstrators"),
    ("episodes", "episodes"),
    ("success", "success"),
    ("mean_length", "mean length"),
    ("mode_counts", "modes"),
]


def _short(env_id: str) -> str:
    return env_id.split("/")[-1].removesuffix("-v0")


def _figure(env: gym.Env, n_panels: int) -> tuple[Any, list[Any], bool]:
    """A figure with one panel per mix: side by side for squarish maps, stacked
    (legend to the right) for wide ones such as a long course."""
    from matplotlib.figure import Figure

    aspect, to_scale = map_aspect(env)
    wide = aspect > 2.0
    if not to_scale:
        # a 1 km road is not drawn to scale: give it a readable height
        aspect = min(aspect, 5.0)
    if wide:
        width = 11.0
        fig = Figure(figsize=(width, n_panels * (0.8 * width / aspect + 0.9) + 0.4), layout="constrained")
        axes = list(fig.subplots(n_panels, 1, squeeze=False)[:, 0])
    else:
        fig = Figure(figsize=(4.6 * n_panels, 4.6 / aspect + 0.6), layout="constrained")
        axes = list(fig.subplots(1, n_panels, squeeze=False)[0])
    return fig, axes, wide


def expert_tour(
    out_dir: str | os.PathLike = "results",
    n_episodes: int | None = None,
    seed: int = 0,
    fast: bool = False,
    env_ids: Sequence[str] | None = None,
    verbose: bool = True,
) -> list[dict[str, Any]]:
    """Run the tour; returns one row per (env, mix) and writes one figure per env.

    Each row: ``env`` (short name), ``env_id``, ``mix``, ``demonstrators`` (e.g.
    ``"many: left:0.5,right:0.5"``), ``weights``, ``episodes``, ``success_rate``,
    ``ci95`` (lo, hi), ``success`` (text with the interval), ``mean_length``,
    ``mode_counts`` ({mode: episodes}, in the env's ``MODES`` order) and ``figure``
    (the path of the env's figure). ``n_episodes`` defaults to 100 (20 with
    ``fast``); ``env_ids`` to every env of the kit. Prints the table if ``verbose``.
    """
    from matplotlib.figure import Figure

    import course_il
    from course_il.experts import mixes
    from course_il.viz import plot_trajectories

    n = n_episodes if n_episodes is not None else (N_EPISODES_FAST if fast else N_EPISODES)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n_episodes must be an integer >= 1, got {n_episodes!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()

    rows: list[dict[str, Any]] = []
    for env_id in [resolve_env_id(e) for e in (env_ids or course_il.ENV_IDS)]:
        env = gym.make(env_id)
        env_mixes = mixes(env_id)
        figure_path = out / f"tour_{_short(env_id)}.png"
        fig, axes, wide = _figure(env, len(env_mixes))
        # identical grid paths would hide each other: shift each a little
        jitter = 0.12 if isinstance(env.action_space, gym.spaces.Discrete) else 0.0
        for ax, (mix_name, demos) in zip(axes, env_mixes.items()):
            trajs = collect_trajectories(env_id, demos, n, seed=seed, progress=False)
            result = summarize(trajs, env_modes(env))
            lo, hi = result.ci95
            rows.append({
                "env": _short(env_id),
                "env_id": env_id,
                "mix": mix_name,
                "demonstrators": f"{mix_name}: {demos.describe()}",
                "weights": dict(demos.weights),
                "episodes": result.n_episodes,
                "success_rate": result.success_rate,
                "ci95": result.ci95,
                "success": f"{100 * result.success_rate:.1f}% [{100 * lo:.1f}, {100 * hi:.1f}]",
                "mean_length": round(result.mean_length, 1),
                "mode_counts": result.mode_counts,
                "figure": str(figure_path),
            })
            plot_trajectories(env, trajs[:MAX_PLOTTED], ax=ax, jitter=jitter, seed=seed, legend="outside" if wide else True,
                              title=f"{mix_name}: {demos.describe()}  ({min(n, MAX_PLOTTED)} of {n} episodes)")
        fig.suptitle(f"{_short(env_id)}: expert demonstrations, coloured by mode", fontsize=12)
        fig.savefig(figure_path, dpi=110)
        env.close()

    if verbose:
        print("Expert tour: scripted demonstrators, success with its 95 % Wilson interval")
        print(format_table(rows, TABLE_COLUMNS))
        print(f"figures: {', '.join(sorted({r['figure'] for r in rows}))}  ({time.perf_counter() - started:.1f} s)")
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m course_il.tour", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out-dir", default="results", help="where the figures go (default: results)")
    parser.add_argument("--episodes", type=int, default=None, help=f"episodes per env and mix (default: {N_EPISODES}, fast {N_EPISODES_FAST})")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--fast", action="store_true", default=fast_mode(),
                        help="fewer episodes (also COURSE_IL_FAST=1)")
    args = parser.parse_args(argv)
    if args.episodes is not None and args.episodes < 1:
        print(f"error: --episodes must be at least 1, got {args.episodes}", file=sys.stderr)
        return 2
    expert_tour(args.out_dir, args.episodes, args.seed, args.fast)
    return 0


if __name__ == "__main__":
    sys.exit(main())
