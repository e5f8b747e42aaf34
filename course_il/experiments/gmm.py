"""Notebook 02's experiment: Gaussian-mixture policies trained by maximum likelihood.

The policy is :class:`course_il.policies.gmm.GMMPolicy` (the notebook-01 MLP
trunk, a mixture head) with notebook 02's exercise functions ``gmm_log_prob``
and ``gmm_sample`` (from ``--impl``) as plug-ins, trained with the kit's
``train_loop`` on the negative log-likelihood and acting by sampling at the
recipe's temperature (:data:`course_il.policies.gmm.GMM_FULL`).

Claims (each over the training seeds, >= 5, pooled with a 95 % interval and the worst seed):

* **C2-GMM** (ObstacleAvoid, many demonstrators): the GMM (K >= 2) succeeds
  >= 95 % and passes the forks both ways (each side 30-70 % of the forks it
  passes), while a single Gaussian with a learned variance (K = 1) stays <= 30 %.
* **C2-GMM-Highway** (Highway, many demonstrators): the GMM succeeds >= 85 %
  and all three styles appear among its episodes, while MSE stays <= 30 %.

The helpers here (fork sides, states in front of a fork, the mixture's density
on a grid of actions) are the notebook's too.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import torch

from course_il.reproduce import (Claim, Context, eval_seed, fmt_per_seed, fmt_rate, fmt_worst, head_row, pooled,
                                 pooled_high, rate)

OBSTACLE = "course_il/ObstacleAvoid-v0"
HIGHWAY = "course_il/Highway-v0"
NOTEBOOK = "02_gaussian_mixtures"
SIDE_SHARE = (0.30, 0.70)
"""each side's share of the forks passed, for "uses both ways round\""""

GOALS = {
    "C2-GMM": "on many-demonstrator ObstacleAvoid a GMM policy (K >= 2) succeeds >= 95 % and passes the forks "
              "both ways (each side 30-70 % of the forks it passes), while K = 1 with a learned variance stays <= 30 %",
    "C2-GMM-Highway": "on many-demonstrator Highway the GMM policy succeeds >= 85 % and all three styles appear in "
                      "its episodes, while MSE stays <= 30 %",
}


# ------------------------------------------------------------------ helpers (also the notebook's)


def fork_sides(trajectories) -> dict[str, int]:
    """How many forks of ObstacleAvoid were passed on the left (``L``) and on the right (``R``), all episodes."""
    out = {"L": 0, "R": 0}
    for t in trajectories:
        for side in (t.final_info or {}).get("fork_sides", ""):
            out[side] += 1
    return out


def side_share(sides: dict[str, int]) -> float | None:
    """The left share of the forks passed (None if none was passed)."""
    n = sides["L"] + sides["R"]
    return sides["L"] / n if n else None


def decision_obs(env_id: str = OBSTACLE, fork: int = 1, d: float | None = None, y: float = 0.0) -> np.ndarray:
    """The observation (O,) at the exit of the channel in front of fork ``fork``: where the demonstrators split.

    ``d`` is the distance to the obstacle's centre along the course (default: 0.06 past the exit of the
    channel, ``-exit_distance + 0.06``, the first step of every demonstration after the channel),
    ``y`` the lateral offset (0: the centre line, where every channel ends).
    """
    import gymnasium as gym

    env = gym.make(env_id).unwrapped
    c = env.course
    d = -c.exit_distance + 0.06 if d is None else d
    return np.asarray(env.pos_to_obs(np.array([[c.fork_x[fork] + d, y]])), dtype=np.float32)[0]


def nearby_actions(demos, obs: np.ndarray, radius: float = 0.005) -> np.ndarray:
    """The demonstrated actions (M, D) at states within ``radius`` (max-norm, observation units) of ``obs``.

    On ObstacleAvoid only the lateral offset and the phase count (not the progress), so the states in
    front of every fork are pooled: 0.005 is 0.01 world units sideways and 0.015 along the course.
    """
    o = np.asarray(demos.obs)
    dims = slice(1, None) if demos.env_id == OBSTACLE else slice(None)
    near = np.abs(o[:, dims] - np.asarray(obs)[None, dims]).max(axis=1) <= radius
    return np.asarray(demos.act)[near]


@torch.no_grad()
def mixture_density(policy, obs: np.ndarray, lim: tuple[tuple[float, float], tuple[float, float]],
                    n: int = 120) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The policy's density pi(a | obs) on an ``n x n`` grid of 2-D actions: (A0, A1, density), each (n, n)."""
    a0, a1 = np.meshgrid(np.linspace(*lim[0], n), np.linspace(*lim[1], n))
    grid = torch.as_tensor(np.stack([a0.ravel(), a1.ravel()], axis=1), dtype=torch.float32)
    o = torch.as_tensor(obs, dtype=torch.float32).reshape(1, -1).expand(len(grid), -1)
    logp = policy.log_prob(o, grid).double()
    return a0, a1, torch.exp(logp).reshape(n, n).numpy()


_LABEL_OFFSETS = ((6, 4), (6, -12), (-44, 4), (-44, -12), (6, 16), (6, -24), (-44, 16), (-44, -24), (6, 28),
                  (6, -36))
"""where a component's weight label may go, in points from its cross, nearest first"""


def _free_offset(ax, xy: tuple[float, float], text: str, fontsize: float,
                 placed: list[tuple[float, float, float, float]]) -> tuple[int, int]:
    """The first of ``_LABEL_OFFSETS`` whose label box (estimated from the text's length) overlaps none of
    the boxes ``placed`` so far (display units), appended to ``placed``; the nearest one if all overlap."""
    px = ax.figure.dpi / 72.0
    x, y = ax.transData.transform(xy)
    width, height = 0.62 * fontsize * len(text) * px, 1.25 * fontsize * px
    for dx, dy in _LABEL_OFFSETS:
        box = (x + dx * px, y + dy * px, x + dx * px + width, y + dy * px + height)
        if all(box[2] <= b[0] or b[2] <= box[0] or box[3] <= b[1] or b[3] <= box[1] for b in placed):
            placed.append(box)
            return dx, dy
    dx, dy = _LABEL_OFFSETS[0]
    placed.append((x + dx * px, y + dy * px, x + dx * px + width, y + dy * px + height))
    return dx, dy


def weight_on_modes(policy, obs: np.ndarray, demo_actions: np.ndarray, axis: int = 1) -> dict[str, float]:
    """Where the mixture's weight sits at ``obs``: on the demonstrated modes or between them.

    The demonstrated actions at nearby states are split into two modes by the sign of action ``axis``
    (ObstacleAvoid's lateral speed: one way round or the other); a component whose mean lies within half
    the distance between the modes' centres of one of them is on that mode. Returns ``{"on_modes",
    "between", "modes_found"}``: summed weights, and how many modes hold a component of weight >= 0.1."""
    demo_actions = np.asarray(demo_actions, dtype=np.float64)
    upper, lower = demo_actions[demo_actions[:, axis] > 0], demo_actions[demo_actions[:, axis] <= 0]
    if not len(upper) or not len(lower):
        raise ValueError("weight_on_modes needs demonstrated actions on both sides (both ways round)")
    centres = np.stack([upper.mean(0), lower.mean(0)])
    radius = 0.5 * float(np.linalg.norm(centres[0] - centres[1]))
    with torch.no_grad():
        logits, means, _ = policy(torch.as_tensor(obs, dtype=torch.float32).reshape(1, -1))
    w, m = torch.softmax(logits, -1)[0].numpy(), means[0].numpy()
    dist = np.linalg.norm(m[:, None, :] - centres[None, :, :], axis=-1)  # (K, 2)
    near = dist.min(1) <= radius
    held = [bool(np.any((dist[:, j] <= radius) & (dist[:, j] == dist.min(1)) & (w >= 0.1))) for j in range(2)]
    return {"on_modes": float(w[near].sum()), "between": float(w[~near].sum()), "modes_found": int(sum(held))}


def plot_mixture(ax, policy, obs: np.ndarray, demo_actions: np.ndarray | None = None,
                 lim=((0.25, 0.65), (-0.5, 0.5)), labels=("forward speed (action 0)", "lateral speed (action 1)"),
                 style_actions: dict[str, np.ndarray] | None = None):
    """The mixture's density at ``obs`` over the 2-D action space (grey, density ** 0.4), its component means
    (crosses sized by weight), the demonstrated actions at nearby states (dots) and, optionally, each
    style's own action there (labelled stars)."""
    import matplotlib.colors as mcolors

    a0, a1, dens = mixture_density(policy, obs, lim)
    ax.pcolormesh(a0, a1, dens, cmap="Greys", shading="auto", norm=mcolors.PowerNorm(0.4, vmin=0.0, vmax=float(dens.max())))
    with torch.no_grad():
        logits, means, _ = policy(torch.as_tensor(obs, dtype=torch.float32).reshape(1, -1))
    w = torch.softmax(logits, -1)[0].numpy()
    m = means[0].numpy()
    ax.set(xlim=lim[0], ylim=lim[1])  # before the labels: their places are found in display units
    placed: list[tuple[float, float, float, float]] = []
    for k in np.argsort(-w):
        if w[k] >= 0.01:
            ax.plot(m[k, 0], m[k, 1], "x", color="#D55E00", ms=4 + 14 * w[k], mew=2)
            text = f"w={w[k]:.2f}"
            ax.annotate(text, (m[k, 0], m[k, 1]), textcoords="offset points",
                        xytext=_free_offset(ax, (m[k, 0], m[k, 1]), text, 8, placed), fontsize=8, color="#D55E00")
    if demo_actions is not None and len(demo_actions):
        ax.scatter(demo_actions[:, 0], demo_actions[:, 1], s=9, color="#0072B2", alpha=0.6, zorder=3,
                   label=f"demonstrated actions at nearby states ({len(demo_actions)})")
    for name, act in (style_actions or {}).items():
        ax.plot(act[0], act[1], "*", ms=13, color="#009E73", mec="black", zorder=4)
        ax.annotate(name, (act[0], act[1]), textcoords="offset points", xytext=(6, -10), fontsize=8, color="#006d50")
    ax.plot([], [], "x", color="#D55E00", mew=2, label="component means (size: weight)")
    ax.set(xlim=lim[0], ylim=lim[1], xlabel=labels[0], ylabel=labels[1])
    ax.legend(loc="lower left", fontsize=7, framealpha=0.85)
    return ax


_TRAINED: dict = {}
"""GMM policies trained in this process, by (env, mix, exercises, recipe, seed): C2-GMM-Highway's and C3's
K = 5 runs are one training (reproduce.JOB_GROUPS keeps both experiments in one worker)"""


def train_gmm(env_id: str, mix: str, ex, recipe, seed: int, **changes):
    """One GMM policy trained with the kit's ``train_loop`` on ``mix`` demos: a ``TrainedPolicy``.

    The same arguments give the same policy, so a second call returns the first one's (trained once per
    process); evaluating it does not change it."""
    recipe = recipe.replace(**changes) if changes else recipe
    key = (env_id, mix, id(ex), recipe, seed)
    if key not in _TRAINED:
        _TRAINED[key] = (_train_gmm(env_id, mix, ex, recipe, seed), ex)  # ex kept alive: its id stays its own
    return _TRAINED[key][0]


def _train_gmm(env_id: str, mix: str, ex, recipe, seed: int):
    from course_il.data import collect_demos
    from course_il.experts import mixes
    from course_il.policies.gmm import nll_loss
    from course_il.train import train_bc, train_loop

    demos = collect_demos(env_id, mixes(env_id)[mix], recipe.n_demos, seed=seed, progress=False)

    def make_policy(obs_dim: int, act_dim: int, r) -> torch.nn.Module:
        return r.make_policy(obs_dim, act_dim, ex.gmm_log_prob, ex.gmm_sample, actions=demos.tensors()[1])

    return train_bc(env_id, mixes(env_id)[mix], train_loop, nll_loss, recipe, seed=seed, make_policy=make_policy,
                    demos=demos)


def evaluate_head(env_id: str, policy, recipe, seed: int, **act_kwargs):
    """(EvalResult with trajectories, ms per action) of a policy head's seeded agent."""
    from course_il.evaluate import evaluate
    from course_il.policies import TorchAgent

    t0 = time.perf_counter()
    res = evaluate(env_id, TorchAgent(policy, seed=seed, **act_kwargs), n_episodes=recipe.n_eval,
                   seed=eval_seed(seed), keep_trajectories=True)
    steps = sum(len(t) for t in res.trajectories)
    return res, 1000 * (time.perf_counter() - t0) / max(1, steps)


def _run(env_id: str, mix: str, ex, recipe, seed: int, **act_kwargs) -> tuple[dict, Any, Any]:
    trained = train_gmm(env_id, mix, ex, recipe, seed)
    res, ms = evaluate_head(env_id, trained.policy, recipe, seed, **act_kwargs)
    with torch.no_grad():
        obs, _ = trained.demos.tensors()
        weights = trained.policy.weights(obs).mean(0).numpy()
    run = {"seed": seed, "successes": res.n_success, "episodes": res.n_episodes, "train_s": trained.seconds,
           "ms_per_action": ms, "final_loss": float(np.mean(trained.losses[-50:])), "modes": dict(res.mode_counts),
           "end_reasons": dict(res.end_reasons), "mean_weights": sorted(np.round(weights, 3).tolist(), reverse=True)}
    if env_id == OBSTACLE:
        run["sides"] = fork_sides(res.trajectories)
    return run, trained, res


def _sides_total(runs: list[dict]) -> dict[str, int]:
    return {s: sum(r["sides"][s] for r in runs) for s in ("L", "R")}


def _fmt_sides(s: dict[str, int]) -> str:
    share = side_share(s)
    return "no fork passed" if share is None else f"L {100 * share:.0f}% / R {100 * (1 - share):.0f}% of {s['L'] + s['R']} forks"


# ------------------------------------------------------------------ C2-GMM


def gmm_obstacle(ctx: Context) -> list[Claim]:
    from course_il.evaluate import format_table

    ex = ctx.exercises(NOTEBOOK)
    gmm = ctx.recipe_for("gmm")
    single = gmm.replace(n_components=1)
    t = gmm.temperature
    settings = {f"GMM K={gmm.n_components}": (gmm, {"mode": "sample", "temperature": t}),
                "Gaussian K=1": (single, {"mode": "sample", "temperature": t})}
    results: dict[str, dict] = {}
    for name, (recipe, act) in settings.items():
        runs, keep = [], {}
        for seed in recipe.train_seeds:
            run, trained, res = _run(OBSTACLE, "many", ex, recipe, seed, **act)
            runs.append(run)
            keep[seed] = (trained, res)
            print(f"  {name} seed {seed}: {100 * run['successes'] / run['episodes']:.0f}% success, "
                  f"{_fmt_sides(run['sides'])}, {run['train_s']:.0f} s training", flush=True)
        results[name] = {"runs": runs, "keep": keep}
    g_name = f"GMM K={gmm.n_components}"
    g = pooled(results[g_name]["runs"])
    k1 = pooled_high(results["Gaussian K=1"]["runs"])
    g_sides = _sides_total(results[g_name]["runs"])
    share = side_share(g_sides)
    per_seed_share = [side_share(r["sides"]) for r in results[g_name]["runs"]]
    g["sides"], g["left_share"], g["left_share_per_seed"] = g_sides, share, per_seed_share
    k1["sides"] = _sides_total(results["Gaussian K=1"]["runs"])
    both_ways = share is not None and SIDE_SHARE[0] <= share <= SIDE_SHARE[1]
    for name, res in ((g_name, g), ("Gaussian K=1", k1)):
        runs = results[name]["runs"]
        ctx.heads.append(head_row(f"{name} (sample, T={t:g})", OBSTACLE, "many", res,
                                  modes=_fmt_sides(_sides_total(runs)),
                                  train_s=float(np.mean([r["train_s"] for r in runs])),
                                  ms_per_action=float(np.mean([r["ms_per_action"] for r in runs]))))
    rows = []
    for name, res in ((g_name, g), ("Gaussian K=1", k1)):
        for r in results[name]["runs"]:
            rows.append({"head": name, "seed": r["seed"], "success": f"{100 * r['successes'] / r['episodes']:.0f}%",
                         "fork sides": _fmt_sides(r["sides"]), "mean weights": " ".join(f"{w:.2f}" for w in r["mean_weights"]),
                         "final NLL": f"{r['final_loss']:.3f}", "train s": f"{r['train_s']:.0f}",
                         "end reasons": ", ".join(f"{k} {v}" for k, v in r["end_reasons"].items() if v)})
    figures = _obstacle_figures(ctx, results, g_name)
    ctx.sections.append("\n".join([
        "## C2-GMM: a Gaussian mixture takes one way round at a time", "",
        f"ObstacleAvoid, many demonstrators, NLL of a Gaussian-mixture head: {gmm.describe()}; K={gmm.n_components}, "
        f"std floor {gmm.min_std:g}, acting by sampling at temperature {t:g}. The same recipe with K=1 is a single "
        "Gaussian with a learned, state-dependent variance.", "",
        format_table([{"head": n, "success [95% CI]": fmt_rate(x), "worst seed": fmt_worst(x), "per seed": fmt_per_seed(x),
                       "fork sides": _fmt_sides(x["sides"])} for n, x in ((g_name, g), ("Gaussian K=1", k1))],
                     ["head", "success [95% CI]", "worst seed", "per seed", "fork sides"], markdown=True), "",
        "### per seed", "", format_table(rows, list(rows[0]), markdown=True), "",
        *[f"![{f.stem}]({f.name})" for f in figures], ""]))
    holds = g["rate"] >= 0.95 and both_ways and k1["rate"] <= 0.30
    return [Claim("C2-GMM", GOALS["C2-GMM"], {"gmm": g, "k1": k1, "recipe": gmm.describe(), "temperature": t}, holds,
                  f"GMM {fmt_rate(g)} (worst {fmt_worst(g)}), sides {_fmt_sides(g_sides)}; "
                  f"K=1 {fmt_rate(k1)} (worst {fmt_worst(k1)})", points_right=g["ci95"][0] > k1["ci95"][1])]


def _obstacle_figures(ctx: Context, results: dict, g_name: str) -> list:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from course_il.viz import plot_trajectories

    seed = ctx.seeds[0]
    paths = []
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), layout="constrained")
    obs = decision_obs()
    for ax, name in zip(axes, (g_name, "Gaussian K=1")):
        trained, _ = results[name]["keep"][seed]
        plot_mixture(ax, trained.policy, obs, nearby_actions(trained.demos, obs))
        ax.set_title(f"{name} (seed {seed}): pi(a | s) at the exit of a channel")
    path = ctx.figure("c2_gmm_mixture")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    paths.append(path)
    from course_il.viz import figure_for

    fig, axes = figure_for(OBSTACLE, rows=2)
    for ax, name in zip(axes, (g_name, "Gaussian K=1")):
        _, res = results[name]["keep"][seed]
        plot_trajectories(OBSTACLE, res.trajectories[:30], ax=ax, color_by="mode", legend="below")
        ax.set_title(f"{name} (seed {seed}): {100 * res.success_rate:.0f}% success (30 episodes shown, coloured by the "
                     "way they went)")
    path = ctx.figure("c2_gmm_rollouts")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    paths.append(path)
    return paths


# ------------------------------------------------------------------ C2-GMM-Highway


def gmm_highway(ctx: Context) -> list[Claim]:
    from course_il.evaluate import evaluate, format_table
    from course_il.experts import mixes
    from course_il.policies import TorchAgent
    from course_il.train import train_bc

    ex = ctx.exercises(NOTEBOOK)
    gmm = ctx.recipe_for("gmm")
    runs, keep = [], {}
    for seed in gmm.train_seeds:
        run, trained, res = _run(HIGHWAY, "many", ex, gmm, seed, mode="sample", temperature=gmm.temperature)
        runs.append(run)
        keep[seed] = (trained, res)
        print(f"  GMM Highway seed {seed}: {100 * run['successes'] / run['episodes']:.0f}% success, modes {run['modes']}",
              flush=True)
    g = pooled(runs)
    modes = {}
    for r in runs:
        for k, v in r["modes"].items():
            modes[k] = modes.get(k, 0) + v
    styles_seen = [m for m, v in modes.items() if m != "none" and v > 0]  # patient, overtake_left, overtake_right
    # MSE with notebook 01's exercises, the recipe of C1-Highway
    ex01 = ctx.exercises("01_behavior_cloning")
    mse_runs = []
    for seed in ctx.recipe.train_seeds:
        trained = train_bc(HIGHWAY, mixes(HIGHWAY)["many"], ex01.fit, ex01.mse_bc_loss, ctx.recipe, seed=seed)
        res = evaluate(HIGHWAY, TorchAgent(trained.policy), n_episodes=ctx.recipe.n_eval, seed=eval_seed(seed))
        mse_runs.append({"seed": seed, "successes": res.n_success, "episodes": res.n_episodes,
                         "modes": dict(res.mode_counts), "train_s": trained.seconds})
    mse = pooled_high(mse_runs)
    ctx.heads.append(head_row(f"GMM K={gmm.n_components} (sample, T={gmm.temperature:g})", HIGHWAY, "many", g,
                              modes=", ".join(f"{k} {v}" for k, v in modes.items() if v),
                              train_s=float(np.mean([r["train_s"] for r in runs])),
                              ms_per_action=float(np.mean([r["ms_per_action"] for r in runs]))))
    figures = _highway_figures(ctx, keep)
    rows = [{"seed": r["seed"], "success": f"{100 * r['successes'] / r['episodes']:.0f}%",
             "modes": ", ".join(f"{k} {v}" for k, v in r["modes"].items() if v),
             "end reasons": ", ".join(f"{k} {v}" for k, v in r["end_reasons"].items() if v),
             "mean weights": " ".join(f"{w:.2f}" for w in r["mean_weights"]), "train s": f"{r['train_s']:.0f}"} for r in runs]
    ctx.sections.append("\n".join([
        "## C2-GMM-Highway: three styles, one mixture", "",
        f"Highway, many demonstrators (patient, overtake left, overtake right): {gmm.describe()}. MSE baseline: "
        f"notebook 01's fit and loss, {ctx.recipe.describe()}.", "",
        format_table([{"head": "GMM", "success [95% CI]": fmt_rate(g), "worst seed": fmt_worst(g), "per seed": fmt_per_seed(g)},
                      {"head": "MSE", "success [95% CI]": fmt_rate(mse), "worst seed": fmt_worst(mse), "per seed": fmt_per_seed(mse)}],
                     ["head", "success [95% CI]", "worst seed", "per seed"], markdown=True), "",
        format_table(rows, list(rows[0]), markdown=True), "", *[f"![{f.stem}]({f.name})" for f in figures], ""]))
    holds = g["rate"] >= 0.85 and len(styles_seen) == 3 and mse["rate"] <= 0.30
    return [Claim("C2-GMM-Highway", GOALS["C2-GMM-Highway"], {"gmm": g, "modes": modes, "mse": mse}, holds,
                  f"GMM {fmt_rate(g)} (worst {fmt_worst(g)}), styles seen {len(styles_seen)}/3; "
                  f"MSE {fmt_rate(mse)} (worst {fmt_worst(mse)})", points_right=g["ci95"][0] > mse["ci95"][1])]


def highway_decision(demos) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
    """The first state of a demonstration at which the three styles' actions differ by > 0.5 in some dimension:
    (obs (O,), {style: its action there}, the demonstrated actions at the first decision state of every episode)."""
    import gymnasium as gym

    from course_il.experts import make_expert, styles

    env = gym.make(HIGHWAY)
    names = styles(HIGHWAY)
    experts = {s: make_expert(env, s) for s in names}
    labels = np.stack([np.asarray(experts[s].label(demos.obs), dtype=np.float32) for s in names], axis=1)  # (N, S, D)
    env.close()
    spread = (labels.max(1) - labels.min(1)).max(1)
    starts = np.concatenate([[0], demos.episode_ends[:-1]])
    rows = [s + int(np.argmax(spread[s:e] > 0.5)) for s, e in zip(starts, demos.episode_ends) if np.any(spread[s:e] > 0.5)]
    i = rows[0]
    return (np.asarray(demos.obs[i], dtype=np.float32), {s: labels[i, j] for j, s in enumerate(names)},
            np.asarray(demos.act)[rows])


def _highway_figures(ctx: Context, keep: dict) -> list:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    seed = ctx.seeds[0]
    trained, _ = keep[seed]
    obs, style_act, demo_act = highway_decision(trained.demos)
    fig, ax = plt.subplots(figsize=(6, 4.6), layout="constrained")
    plot_mixture(ax, trained.policy, obs, demo_act, lim=((-1.1, 1.1), (-1.15, 1.1)),
                 labels=("steering (action 0)", "acceleration (action 1)"), style_actions=style_act)
    ax.set_title(f"GMM on Highway (seed {seed}): pi(a | s) at the first decision state")
    path = ctx.figure("c2_gmm_highway_mixture")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]


EXPERIMENTS = {
    "gmm_obstacle": (gmm_obstacle, ("C2-GMM",)),
    "gmm_highway": (gmm_highway, ("C2-GMM-Highway",)),
}
