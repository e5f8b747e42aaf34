"""Notebook 04's experiments: diffusion policies, DDPM against DDIM, and diffusion against the mixture.

The diffusion policy (``course_il.policies.diffusion``) is built from the
exercise functions of notebook 04 (``cosine_beta_schedule``, ``diffusion_loss``,
``ddpm_sample``, ``ddim_sample``, from ``--impl``) and trained with the kit's
``train_loop``; each action of an episode is sampled afresh, evaluation runs in
lockstep (one batched sampler call per step for all live episodes).

Claims:

* **C2-diffusion** (ObstacleAvoid, many demonstrators): the diffusion policy
  (DDPM, all T = 100 steps) succeeds >= 90 % and uses both ways round (each
  side 30-70 % of the forks passed); DDIM with 10 steps at the recipe's eta
  (``ddim_eta``: 1 in the profiles, DDPM's posterior noise on the strided
  steps) is within 5 points of DDPM. The deterministic DDIM-10 (eta 0) is
  measured beside it. Also the heads-table rows on ObstacleAvoid and Highway,
  and the success / time against the number of DDIM steps (at the recipe's eta).
* **C3** (Highway, three styles): diffusion against Gaussian mixtures, the
  mixture forced to K = 2 components against three styles and the best of
  K in ``C3_COMPONENTS``, all with 95 % intervals. The claim holds when
  diffusion beats the K = 2 mixture (its pooled interval lies above the
  mixture's pooled rate); the summary says how it compares with the best K.
  Needs notebook 02 (``gmm_log_prob``, ``gmm_sample``) and
  ``course_il.policies.gmm``; without them it is "not run".
"""

from __future__ import annotations

from functools import partial
from typing import Any

import numpy as np
import torch

from course_il.evaluate import counts, pooled, side_share, summed
from course_il.reproduce import Claim, Context, fmt_per_seed, fmt_rate, fmt_worst, head_row
from course_il.train_heads import train_and_evaluate, train_diffusion, train_gmm

OBSTACLE = "course_il/ObstacleAvoid-v0"
HIGHWAY = "course_il/Highway-v0"
NOTEBOOK = "04_diffusion"
GMM_NOTEBOOK = "02_gaussian_mixtures"
DDIM_SWEEP = {"fast": (2, 5, 10, 20, 50, 100), "default": (2, 5, 10, 20), "full": (2, 5, 10, 20, 50, 100)}
"""DDIM step counts of the sweep per profile (on the first seed's ObstacleAvoid network); the default profile
leaves out 50 and 100, which cost 1.5 DDPM evaluations and sit within a few points of 20 in the full profile"""
C3_COMPONENTS = (2, 3, 5)
SIDE_SHARE = (0.30, 0.70)
DDIM_GAP = 0.05

GOALS = {
    "C2-diffusion": "on many-demonstrator ObstacleAvoid the diffusion policy (DDPM, 100 steps) succeeds >= 90 % and "
                    "uses both ways round (each side 30-70 % of the forks); DDIM with 10 steps at eta = 1 (DDPM's "
                    "noise on the strided steps) is within 5 points of DDPM; the deterministic DDIM-10 (eta = 0) is "
                    "measured beside it",
    "C3": "on many-demonstrator Highway (three styles) diffusion beats a Gaussian mixture forced to K = 2; "
          "measured against the best K too, with 95 % intervals",
}


_HIGHWAY_DDPM: dict = {}
"""(impl, seed, recipe) -> the Highway DDPM run of ``diffusion_heads``, reused by ``diffusion_vs_gmm``"""


def _left_share(runs: list[dict]) -> float | None:
    return side_share(summed(runs, "sides"))


def _mean(runs: list[dict], key: str) -> float:
    return float(np.mean([r[key] for r in runs]))


# ------------------------------------------------------------------ C2-diffusion


def diffusion_heads(ctx: Context) -> list[Claim]:
    ex = ctx.exercises(NOTEBOOK)
    r = ctx.recipe_for("diffusion")
    ddim_key, det_key = ddim_names(r)
    samplers = {"DDPM": {"sampler": "ddpm"}, ddim_key: {"sampler": "ddim", "n_steps": r.ddim_steps, "eta": r.ddim_eta},
                det_key: {"sampler": "ddim", "n_steps": r.ddim_steps, "eta": 0.0}}  # one row when ddim_eta = 0
    first = r.train_seeds[0]
    # the first seed's ObstacleAvoid network also plays the same episodes with n DDIM steps (at the recipe's eta)
    sweep_steps = [n for n in DDIM_SWEEP[ctx.profile] if n <= r.T]
    with_sweep = samplers | {f"DDIM {n} steps": {"sampler": "ddim", "n_steps": n, "eta": r.ddim_eta}
                             for n in sweep_steps}
    results: dict[str, dict[str, list[dict]]] = {}
    sweep: dict[int, list[dict]] = {}
    keep: dict[str, Any] = {}
    for env_id in (OBSTACLE, HIGHWAY):
        agents = (lambda seed: with_sweep if seed == first else samplers) if env_id == OBSTACLE else samplers
        heads = train_and_evaluate(env_id, partial(train_diffusion, ex, env_id, recipe=r), r.train_seeds, r.n_eval,
                                   agents, label=env_id.split("/")[-1])
        results[env_id] = {name: heads.runs(name) for name in samplers}
        for name in samplers:
            keep[(env_id, name)] = heads.result(first, name)
        if env_id == OBSTACLE:
            keep["policy"] = (heads.trained[first].policy, heads.trained[first].demos)
            sweep = {n: heads.runs(f"DDIM {n} steps") for n in sweep_steps}
        else:
            for run in results[env_id]["DDPM"]:
                _HIGHWAY_DDPM[(str(ctx.impl), run["seed"], r)] = run
        for name in samplers:
            runs = results[env_id][name]
            ctx.heads.append(head_row(f"diffusion {name}", env_id, "many", pooled(runs), runs=runs))

    ddpm_runs, ddim_runs = results[OBSTACLE]["DDPM"], results[OBSTACLE][ddim_key]
    ddpm, ddim, det = pooled(ddpm_runs), pooled(ddim_runs), pooled(results[OBSTACLE][det_key])
    share = _left_share(ddpm_runs)
    sweep_rates = {n: pooled(runs) for n, runs in sweep.items()}
    figures = [_denoising_figure(ctx, ex, *keep["policy"])] + _figures(ctx, keep, sweep_rates, {n: _mean(runs, "ms_per_action") for n, runs in sweep.items()}, ddpm, r)
    holds = (ddpm["rate"] >= 0.90 and share is not None and SIDE_SHARE[0] <= share <= SIDE_SHARE[1]
             and abs(ddim["rate"] - ddpm["rate"]) <= DDIM_GAP)
    rows = []
    for env_id in (OBSTACLE, HIGHWAY):
        for name, runs in results[env_id].items():
            p = pooled(runs)
            rows.append({"env": env_id.split("/")[-1], "sampler": name, "success [95% CI]": fmt_rate(p),
                         "per seed": fmt_per_seed(p), "worst seed": fmt_worst(p),
                         "left share of forks" if env_id == OBSTACLE else "modes":
                             (f"{100 * _left_share(runs):.0f}%" if _left_share(runs) is not None else "-")
                             if env_id == OBSTACLE else counts(runs),
                         "ms/action": round(_mean(runs, "ms_per_action"), 2)})
    sweep_rows = [{"DDIM steps": n, "success [95% CI]": fmt_rate(p), "per seed": fmt_per_seed(p),
                   "ms/action": round(_mean(sweep[n], "ms_per_action"), 2)} for n, p in sweep_rates.items()]
    from course_il.evaluate import format_table

    ctx.sections.append(
        "## C2-diffusion: a diffusion policy on many demonstrators, DDPM against DDIM\n\n"
        f"Recipe: {r.describe()}; each action sampled afresh from noise, evaluation in lockstep.\n\n"
        + format_table(rows, list(rows[0]), markdown=True)
        + f"\n\nSuccess against the number of DDIM steps at eta {r.ddim_eta:g} (ObstacleAvoid; the network of "
          f"training seed {r.train_seeds[0]}, the same {r.n_eval} episodes for every step count):\n\n"
        + format_table(sweep_rows, list(sweep_rows[0]), markdown=True) + "\n\n"
        + "\n".join(f"![{f.stem}]({f.name})" for f in figures) + "\n")
    measured = {"ddpm": ddpm, "ddim": ddim, "ddim_eta": r.ddim_eta, "ddim_eta0": det,
                "ddpm_left_share": share, "ddim_gap": ddim["rate"] - ddpm["rate"],
                "ddim_eta0_gap": det["rate"] - ddpm["rate"], "ddim_sweep": sweep_rates,
                "highway_ddpm": pooled(results[HIGHWAY]["DDPM"]), "highway_ddim": pooled(results[HIGHWAY][ddim_key]),
                "highway_ddim_eta0": pooled(results[HIGHWAY][det_key]), "recipe": r.describe()}
    share_s = "-" if share is None else f"{100 * share:.0f}%"
    return [Claim("C2-diffusion", GOALS["C2-diffusion"], measured, holds,
                  f"DDPM {fmt_rate(ddpm)} (worst {fmt_worst(ddpm)}), left {share_s}; {ddim_key} "
                  f"{fmt_rate(ddim)} (worst {fmt_worst(ddim)})"
                  + (f"; {det_key} {fmt_rate(det)}" if det_key != ddim_key else ""),
                  # above the 30 % at which C1 calls MSE's averaging a failure on the same data, both ways round
                  points_right=max(ddpm["ci95"][0], ddim["ci95"][0]) > 0.30 and share is not None
                  and 0.0 < share < 1.0)]


def ddim_names(r) -> tuple[str, str]:
    """The DDIM rows of C2-diffusion: at the recipe's eta, and deterministic (eta 0; the same name when the
    recipe's eta is 0, so the table has one row)."""
    return f"DDIM-{r.ddim_steps} (eta {r.ddim_eta:g})", f"DDIM-{r.ddim_steps} (eta 0)"


def fork_state(demos) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(state, fork_obs, fork_act): the demonstrated state just past the first channel exit whose
    neighbourhood is most evenly split between left and right, and the fork states and actions."""
    import gymnasium as gym

    env = gym.make(OBSTACLE)
    course = env.unwrapped.course
    pos = env.unwrapped.obs_to_pos(demos.obs)
    env.close()
    x_exit = course.fork_x[0] - course.exit_distance
    at_fork = (pos[:, 0] > x_exit + 0.1) & (pos[:, 0] < x_exit + 0.7)
    obs, act = torch.from_numpy(demos.obs[at_fork]), torch.from_numpy(demos.act[at_fork])
    d = torch.cdist(obs, obs)
    left = ((d < 0.03) & (act[:, 1] > 0)[None]).sum(1)
    right = ((d < 0.03) & (act[:, 1] < 0)[None]).sum(1)
    return obs[torch.argmax(torch.minimum(left, right))], obs, act


def denoising_paths(ddpm_step, policy, state: torch.Tensor, n: int = 300, seed: int = 1) -> np.ndarray:
    """(T + 1, n, D) the x_t of ``n`` DDPM chains at one state (standardised units), with ``ddpm_step``."""
    g = torch.Generator().manual_seed(seed)
    model, obs = policy.denoiser(), state.repeat(n, 1)
    x = torch.randn((n, policy.act_low.numel()), generator=g)
    path = [x]
    with torch.no_grad():
        for t in reversed(range(policy.T)):
            z = torch.randn(x.shape, generator=g) if t > 0 else torch.zeros_like(x)
            x = ddpm_step(model, obs, x, t, policy.betas, policy.alphas_cumprod, z)
            path.append(x)
    return torch.stack(path).numpy()


def _denoising_figure(ctx: Context, ex: Any, policy: Any, demos: Any):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    state, fork_obs, fork_act = fork_state(demos)
    path = denoising_paths(ex.ddpm_step, policy, state)
    left = path[-1, :, 1] * float(policy.scale[1]) + float(policy.center[1]) > 0
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
    for i in range(path.shape[1]):
        axes[0].plot(path[:, i, 0], path[:, i, 1], color="grey", alpha=0.06, lw=0.8)
    axes[0].scatter(path[0, :, 0], path[0, :, 1], s=4, color="black", alpha=0.3, label="start: noise")
    axes[0].scatter(path[-1, left, 0], path[-1, left, 1], s=8, color="tab:blue", label="end: left")
    axes[0].scatter(path[-1, ~left, 0], path[-1, ~left, 1], s=8, color="tab:orange", label="end: right")
    near = torch.linalg.norm(fork_obs - state, dim=1) < 0.03
    demo = ((fork_act[near] - policy.center) / policy.scale).numpy()
    axes[0].scatter(demo[:, 0], demo[:, 1], marker="x", color="black", s=30, label="demonstrated near here")
    axes[0].set(xlim=(-3, 3), ylim=(-3, 3), xlabel="$v_x$ (standardised)", ylabel="$v_y$ (standardised)",
                title="300 DDPM denoising paths at one fork state")
    axes[0].legend(fontsize=8, loc="lower left")
    ts = np.arange(policy.T, -1, -1)
    axes[1].plot(ts, path[:, left, 1], color="tab:blue", alpha=0.08, lw=0.8)
    axes[1].plot(ts, path[:, ~left, 1], color="tab:orange", alpha=0.08, lw=0.8)
    axes[1].invert_xaxis()
    axes[1].set(xlabel="timestep t (from T - 1 to 0)", ylabel="$v_y$ (standardised)",
                title=f"lateral velocity while denoising: {left.mean():.0%} end left")
    path_png = ctx.figure("c2_denoising")
    fig.savefig(path_png, dpi=110)
    plt.close(fig)
    return path_png


def _figures(ctx: Context, keep: dict, sweep: dict, sweep_ms: dict, ddpm: dict, r) -> list:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    from course_il.viz import figure_for, plot_trajectories

    paths = []
    fig, axes = figure_for(OBSTACLE, rows=2)
    for ax, name in zip(axes, ("DDPM", ddim_names(r)[0])):
        res = keep[(OBSTACLE, name)]
        plot_trajectories(OBSTACLE, res.trajectories[:30], ax=ax, color_by="mode", legend="below")
        ax.set_title(f"diffusion policy, {name}: {100 * res.success_rate:.0f}% success (first training seed)")
    path = ctx.figure("c2_diffusion_rollouts")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    paths.append(path)

    steps = sorted(sweep)
    fig, ax = plt.subplots(figsize=(6.5, 3.4), layout="constrained")
    rates = [sweep[n]["rate"] for n in steps]
    err = [[sweep[n]["rate"] - sweep[n]["ci95"][0] for n in steps], [sweep[n]["ci95"][1] - sweep[n]["rate"] for n in steps]]
    ax.errorbar(steps, rates, yerr=err, marker="o", capsize=3, label="DDIM, first training seed (95% CI)")
    ax.axhline(ddpm["rate"], color="black", ls="--", label=f"DDPM, {r.T} steps")
    ax.set(xscale="log", xticks=steps, xticklabels=[str(n) for n in steps], ylim=(-0.02, 1.02),
           xlabel="denoising steps per action", ylabel="success rate",
           title="ObstacleAvoid, many demonstrators: success and time against DDIM steps")
    ax.xaxis.set_minor_formatter(NullFormatter())  # the log axis's own labels (3x10^0, ...) would cover the steps'
    ax2 = ax.twinx()
    ax2.plot(steps, [sweep_ms[n] for n in steps], color="tab:red", marker="s", alpha=0.6)
    ax2.set_ylabel("ms per action (batched)", color="tab:red")
    ax.legend(loc="lower right", fontsize=8)
    path = ctx.figure("c2_ddim_steps")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    paths.append(path)
    return paths


# ------------------------------------------------------------------ C3


def diffusion_vs_gmm(ctx: Context) -> list[Claim]:
    from course_il.evaluate import format_table

    ex = ctx.exercises(NOTEBOOK)
    gex = ctx.exercises(GMM_NOTEBOOK)
    r = ctx.recipe_for("diffusion")
    g = ctx.recipe_for("gmm")
    results: dict[str, list[dict]] = {}
    for k in C3_COMPONENTS:
        gk = g.replace(n_components=k)
        # notebook 02's recipe and training, means started at demonstrated actions (no collapse)
        results[f"GMM K={k}"] = train_and_evaluate(HIGHWAY, partial(train_gmm, HIGHWAY, "many", gex, gk), gk.train_seeds,
                                                   r.n_eval, {"": {"temperature": gk.temperature}}).runs()
    diffusion = []
    for seed in r.train_seeds:
        cached = _HIGHWAY_DDPM.get((str(ctx.impl), seed, r))  # the same run as C2-diffusion's Highway row
        diffusion.append(cached or train_and_evaluate(HIGHWAY, partial(train_diffusion, ex, HIGHWAY, recipe=r), [seed],
                                                      r.n_eval, {"": {"sampler": "ddpm"}}).runs()[0])
    results["diffusion DDPM"] = diffusion
    rates = {name: pooled(v) for name, v in results.items()}
    k2 = rates["GMM K=2"]
    best_name = max((n for n in rates if n.startswith("GMM")), key=lambda n: rates[n]["rate"])
    best, diff = rates[best_name], rates["diffusion DDPM"]
    holds = diff["ci95"][0] > k2["rate"]
    vs_best = ("beats" if diff["ci95"][0] > best["rate"] else
               "is beaten by" if best["ci95"][0] > diff["rate"] else "is level with")
    rows = [{"head": n, "success [95% CI]": fmt_rate(p), "per seed": fmt_per_seed(p), "worst seed": fmt_worst(p),
             "modes": counts(results[n])} for n, p in rates.items()]
    ctx.sections.append(
        "## C3: diffusion against the Gaussian mixture on three styles (Highway, many demonstrators)\n\n"
        f"GMM: {g.describe()}, K in {C3_COMPONENTS}; diffusion: {r.describe()}; every policy evaluated on "
        f"{r.n_eval} seeded episodes (DDPM for diffusion, the mixture at its recipe's temperature).\n\n"
        + format_table(rows, list(rows[0]), markdown=True)
        + f"\n\nDiffusion {vs_best} the best mixture ({best_name}).\n")
    return [Claim("C3", GOALS["C3"], {"rates": rates, "best_gmm": best_name}, holds,
                  f"diffusion {fmt_rate(diff)} vs GMM K=2 {fmt_rate(k2)}; {vs_best} best {best_name} {fmt_rate(best)}",
                  points_right=diff["rate"] > k2["rate"])]


def _train_loop():
    from course_il.train import train_loop

    return train_loop


EXPERIMENTS = {
    "diffusion_heads": (diffusion_heads, ("C2-diffusion",)),
    "diffusion_vs_gmm": (diffusion_vs_gmm, ("C3",)),
}
NOT_IN_FAST = {
    "diffusion_vs_gmm": "the fast budget is too small for diffusion on the Highway (calibrated on seed 0: DDPM 0 % "
                        "after 3000 steps on 40 demonstrations and after 4000 on 100, against 60 % at the full "
                        "budget); run the default profile",
}
"""experiments the fast profile leaves out, and why: their numbers would point the wrong way"""
