"""Evaluate an agent over seeded episodes: success rate with a 95 % interval,
return, length, and which way the episodes went.

Episode ``i`` of ``evaluate(..., seed=s)`` starts from env seed
``episode_seed(s, i)``, so two agents evaluated with the same seed face the
same starts. The default ``seed=1000`` keeps evaluation apart from data
collection (``collect_demos`` defaults to ``seed=0``); :func:`eval_seed` gives
the evaluation seed of a policy trained with a given seed, as every experiment
and notebook uses it. :func:`fork_sides` and :func:`fork_split` count which way
round ObstacleAvoid's forks the episodes went. Over training seeds, :func:`pooled`
pools per-seed runs into one rate with its interval and the worst seed, and
:func:`summed` / :func:`counts` add up their modes or end reasons.
"""

from __future__ import annotations

import copy
import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from course_il.rollout import Trajectory, env_modes, episode_seed, resolve_env_id, rollout, rollout_batch


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval for a binomial proportion: ``k`` successes in
    ``n`` trials -> (lo, hi). Unlike the normal approximation it stays inside
    [0, 1] and is sensible at k = 0 or k = n (0/10 -> (0, 0.278))."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n (the number of trials) must be an integer >= 1, got {n!r}")
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= k <= n:
        raise ValueError(f"k (the number of successes) must be an integer in 0..{n}, got {k!r}")
    if not z > 0:
        raise ValueError(f"z must be > 0 (1.96 for 95 %), got {z!r}")
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # at k = 0 / k = n the bound is exactly 0 / 1; float rounding would give 1e-17 / 0.9999999999999999
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return lo, hi


@dataclass(eq=False)
class EvalResult:
    """What :func:`evaluate` measured.

    Attributes:
        n_episodes: episodes played.
        success_rate: share of episodes that reached the goal.
        ci95: (lo, hi), the 95 % Wilson interval of the success rate.
        mean_return / mean_length: averages over the episodes.
        mode_counts: episodes per final ``info["mode"]``, in the env's ``MODES`` order.
        end_reasons: episodes per ``end_reason``.
        trajectories: the episodes, if ``keep_trajectories=True``.
    """

    n_episodes: int
    success_rate: float
    ci95: tuple[float, float]
    mean_return: float
    mean_length: float
    mode_counts: dict[str, int]
    end_reasons: dict[str, int]
    trajectories: list[Trajectory] | None = field(default=None, repr=False)

    @property
    def n_success(self) -> int:
        return int(round(self.success_rate * self.n_episodes))

    def mode_fractions(self) -> dict[str, float]:
        """Share of episodes per mode."""
        return {m: c / self.n_episodes for m, c in self.mode_counts.items()}

    def summary(self) -> str:
        """'success 97.0% [91.5, 99.0], return 12.3, length 211, modes left 50 / right 47'."""
        lo, hi = self.ci95
        modes = " / ".join(f"{m} {c}" for m, c in self.mode_counts.items())
        return (
            f"success {100 * self.success_rate:.1f}% [{100 * lo:.1f}, {100 * hi:.1f}] over {self.n_episodes} episodes, "
            f"return {self.mean_return:.2f}, length {self.mean_length:.0f}, modes {modes}"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON data (no trajectories), e.g. for a report."""
        return {
            "n_episodes": self.n_episodes,
            "success_rate": self.success_rate,
            "ci95": list(self.ci95),
            "mean_return": self.mean_return,
            "mean_length": self.mean_length,
            "mode_counts": dict(self.mode_counts),
            "end_reasons": dict(self.end_reasons),
        }


def _ordered_counts(values: list[str | None], order: Sequence[str] = ()) -> dict[str, int]:
    counts = Counter("none" if v is None else str(v) for v in values)
    known = [m for m in order if m in counts]
    return {m: counts[m] for m in known + sorted(set(counts) - set(known))}


def summarize(trajectories: Sequence[Trajectory], modes: Sequence[str] = (), keep_trajectories: bool = False) -> EvalResult:
    """An :class:`EvalResult` from finished episodes (``modes`` orders ``mode_counts``)."""
    n = len(trajectories)
    if n == 0:
        raise ValueError("cannot summarize zero episodes")
    k = sum(bool(t.success) for t in trajectories)
    return EvalResult(
        n_episodes=n,
        success_rate=k / n,
        ci95=wilson_interval(k, n),
        mean_return=float(np.mean([t.episode_return for t in trajectories])),
        mean_length=float(np.mean([len(t) for t in trajectories])),
        mode_counts=_ordered_counts([t.mode for t in trajectories], modes),
        end_reasons=_ordered_counts([t.end_reason for t in trajectories]),
        trajectories=list(trajectories) if keep_trajectories else None,
    )


def evaluate(
    env_id: str | gym.Env,
    agent: Any,
    n_episodes: int = 100,
    seed: int = 1000,
    keep_trajectories: bool = False,
    max_steps: int | None = None,
    progress: bool = False,
    batched: bool | None = None,
) -> EvalResult:
    """Play ``n_episodes`` seeded episodes of ``agent`` and summarize them.

    ``agent``: anything with ``act(obs)`` (optionally ``reset(seed)``). An agent
    that also has ``act_batch(obs (B, O))`` — :class:`course_il.policies.TorchAgent`
    does — plays all episodes in lockstep (``batched=None`` picks that path
    by itself; ``batched=False`` forces one episode after another): one policy
    call per step for all live episodes, which is what makes evaluating a
    diffusion policy affordable. The batched path resets the agent once with
    ``seed`` (a stochastic agent's generator), so the same seed gives the same
    trajectories; for a deterministic agent they equal the sequential ones.

    ``env_id``: a full id, a short name (``"ObstacleAvoid"``) or an env instance
    (e.g. one made with non-default options; it is not closed; the batched
    path makes copies of it with the same spec and keyword arguments).
    """
    if isinstance(n_episodes, bool) or not isinstance(n_episodes, (int, np.integer)) or n_episodes < 1:
        raise ValueError(f"n_episodes must be an integer >= 1, got {n_episodes!r}")
    episode_seed(seed, 0)  # validates seed
    if batched is None:
        batched = callable(getattr(agent, "act_batch", None))
    seeds = [episode_seed(seed, i) for i in range(n_episodes)]
    own_env = not isinstance(env_id, gym.Env)
    env = gym.make(resolve_env_id(env_id)) if own_env else env_id
    try:
        if batched:
            spec = env.spec
            if spec is None:  # a bare env instance: copies of it
                make_env = lambda: copy.deepcopy(env)  # noqa: E731
            else:
                make_env = lambda: gym.make(spec)  # noqa: E731
            trajectories = rollout_batch(make_env, agent, seeds, max_steps=max_steps, agent_seed=seed)
        else:
            from tqdm import tqdm  # not tqdm.auto: that warns on stderr in a kernel without ipywidgets

            trajectories = [
                rollout(env, agent, s, max_steps=max_steps)
                for s in tqdm(seeds, desc="evaluate", unit="ep", disable=not progress, leave=False)
            ]
    finally:
        if own_env:
            env.close()
    return summarize(trajectories, env_modes(env), keep_trajectories)


def eval_seed(train_seed: int) -> int:
    """The evaluation seed of the policy trained with ``train_seed``: apart from every collection seed."""
    return 100_000 + 1000 * int(train_seed)


def fork_split(trajectories) -> list[dict[str, int]]:
    """Per fork of ObstacleAvoid, in course order: how many episodes passed it on the left (``L``) and on the
    right (``R``)."""
    sides = [(t.final_info or {}).get("fork_sides", "") for t in trajectories]
    n = max((len(s) for s in sides), default=0)
    return [{"L": sum(s[i] == "L" for s in sides if len(s) > i), "R": sum(s[i] == "R" for s in sides if len(s) > i)}
            for i in range(n)]


def fork_sides(trajectories) -> dict[str, int]:
    """How many forks of ObstacleAvoid were passed on the left (``L``) and on the right (``R``), all episodes."""
    split = fork_split(trajectories)
    return {"L": sum(d["L"] for d in split), "R": sum(d["R"] for d in split)}


def side_share(sides: dict[str, int]) -> float | None:
    """The left share of the forks passed (None if none was passed)."""
    n = sides["L"] + sides["R"]
    return sides["L"] / n if n else None


# -------------------------------------------------------------------- pooled over training seeds


def rate(successes: int, n: int) -> dict:
    """A success rate with its 95 % Wilson interval, as plain data."""
    lo, hi = wilson_interval(successes, n)
    return {"rate": successes / n if n else float("nan"), "ci95": [lo, hi], "successes": successes, "episodes": n}


def worst_of(per_seed: Sequence[Mapping[str, Any]], key: str = "rate", high: bool = False) -> Mapping[str, Any]:
    """The worst seed's entry of ``per_seed``: the lowest ``key`` (``high=True``: the highest, for a claim that a
    number stays low); the first of equals."""
    return (max if high else min)(per_seed, key=lambda s: s[key])


def pooled(runs: Sequence[Mapping[str, Any]], *, high: bool = False, count: str = "successes",
           total: str = "episodes") -> dict:
    """Pool per-seed runs ``{"seed", "successes", "episodes", ...}`` into one rate with its 95 % Wilson
    interval, the per-seed rates and the worst seed (``worst_seed``, ``worst_seed_rate``; :func:`worst_of`:
    the lowest, or with ``high=True`` the highest, for a claim that a rate stays low). ``count`` / ``total``
    pool other counts the same way (``"inconsistent"`` of ``"samples"``)."""
    if not runs:
        raise ValueError("pooled() needs at least one run")
    r = rate(sum(int(x[count]) for x in runs), sum(int(x[total]) for x in runs))
    per_seed = [{"seed": int(x["seed"]), "rate": x[count] / x[total]} for x in runs]
    worst = worst_of(per_seed, "rate", high)
    r.update(per_seed=per_seed, worst_seed=worst["seed"], worst_seed_rate=worst["rate"])
    return r


def summed(runs: Sequence[Mapping[str, Any]], key: str = "modes") -> dict[str, int]:
    """Per-seed runs' counts ``run[key]`` (``{"patient": 31, ...}``: the modes episodes took, their end reasons,
    the fork sides) summed over the seeds, in the order they first appear."""
    total: dict[str, int] = {}
    for run in runs:
        for k, v in run[key].items():
            total[str(k)] = total.get(str(k), 0) + int(v)
    return total


def fmt_counts(counts: Mapping[str, Any]) -> str:
    """``{"patient": 93, "overtake_left": 34, "none": 0}`` as ``"patient 93, overtake_left 34"`` (zeros left out)."""
    return ", ".join(f"{k} {v}" for k, v in counts.items() if v)


def counts(runs: Sequence[Mapping[str, Any]], key: str = "modes") -> str:
    """:func:`summed` counts as one line (:func:`fmt_counts`): ``"patient 93, overtake_left 34"``."""
    return fmt_counts(summed(runs, key))


# -------------------------------------------------------------------- tables


def _cell(value: Any, fmt: str | None) -> str:
    if value is None:
        return "-"
    if fmt is not None:
        return format(value, fmt)
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.3g}" if abs(value) < 1e4 else f"{value:,.0f}"
    if isinstance(value, (int, np.integer)):
        return f"{value:,}" if abs(value) >= 1e4 else str(value)
    if isinstance(value, Mapping):
        return " / ".join(f"{k} {_cell(v, None)}" for k, v in value.items()) or "-"
    if isinstance(value, tuple) and len(value) == 2 and all(isinstance(v, float) for v in value):
        return f"[{value[0]:.3g}, {value[1]:.3g}]"
    return str(value)


def format_table(
    rows: Sequence[Mapping[str, Any]],
    columns: Sequence[str | tuple[str, str]] | None = None,
    formats: Mapping[str, str] | None = None,
    markdown: bool = False,
) -> str:
    """An aligned plain-text table (or, with ``markdown=True``, a Markdown pipe table).

    ``rows``: dicts; ``columns``: keys to show, in order, each a key or a
    ``(key, header)`` pair (default: the first row's keys); ``formats``: an
    optional format spec per key (e.g. ``{"success_rate": ".1%"}``). Numbers
    are right-aligned, text left-aligned; a missing value shows as ``-``;
    dicts print as ``a 3 / b 4``.
    """
    if columns is None:
        columns = list(rows[0]) if rows else []
    keys = [c if isinstance(c, str) else c[0] for c in columns]
    headers = [c if isinstance(c, str) else c[1] for c in columns]
    formats = dict(formats or {})
    cells = [[_cell(row.get(k), formats.get(k)) for k in keys] for row in rows]
    numeric = [
        bool(rows) and all(isinstance(row.get(k), (int, float, np.number)) or row.get(k) is None for row in rows)
        for k in keys
    ]
    widths = [max([len(h)] + [len(r[j]) for r in cells]) for j, h in enumerate(headers)]

    if markdown:
        def md(values: Sequence[str]) -> str:
            return "| " + " | ".join(v.replace("|", "\\|") for v in values) + " |"

        rule = "|" + "|".join("---:" if num else "---" for num in numeric) + "|"
        return "\n".join([md(headers), rule] + [md(r) for r in cells])

    def line(values: Sequence[str]) -> str:
        parts = [v.rjust(w) if num else v.ljust(w) for v, w, num in zip(values, widths, numeric)]
        return "  ".join(parts).rstrip()

    out = [line(headers), "  ".join("-" * w for w in widths)]
    out += [line(r) for r in cells]
    return "\n".join(out)


__all__ = ["EvalResult", "counts", "eval_seed", "evaluate", "fmt_counts", "fork_sides", "fork_split", "format_table",
           "pooled", "rate", "side_share", "summarize", "summed", "wilson_interval", "worst_of"]
