"""Figures of a policy head's action distribution (notebooks 02 and 03).

- :func:`plot_mixture`: a Gaussian-mixture head's density over the 2-D action space at one state, its
  component means and the demonstrated actions there (:func:`mixture_density` evaluates it on a grid).
- :func:`plot_joint_histograms`: joint (steer, accel) histograms of the demonstrators and of binned heads
  at the decision states (:mod:`course_il.decisions`).
- :func:`plot_bins_sweep`: success and inconsistent-action rate against the number of bins.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from course_il.decisions import N_SAMPLES, DecisionStates, sample_at, style_of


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


def plot_joint_histograms(axes, ds: DecisionStates, heads: dict[str, Any], n_bins: int, n_samples: int = N_SAMPLES,
                          seed: int = 0, temperature: float | None = None) -> None:
    """(steer, accel) histograms at the decision states: the demonstrators, then each head's samples."""
    from matplotlib.colors import LogNorm

    edges = np.linspace(-1.0, 1.0, n_bins + 1)
    panels = [("demonstrators", ds.demo_act[:, None, :])]
    panels += [(f"{kind} head", sample_at(p, ds.obs, n_samples, seed, temperature)) for kind, p in heads.items()]
    markers = {"patient": "s", "overtake_left": "^", "overtake_right": "v", "before": "o"}
    for ax, (title, acts) in zip(axes, panels):
        flat = acts.reshape(-1, acts.shape[-1])
        share = np.mean(style_of(acts, ds.style_actions) < 0)
        h, _, _ = np.histogram2d(flat[:, 0], flat[:, 1], bins=[edges, edges])
        h = h / max(1, len(flat))
        ax.imshow(np.where(h > 0, h, np.nan).T, origin="lower", extent=(-1, 1, -1, 1), aspect="auto", cmap="viridis",
                  norm=LogNorm(vmin=1e-3, vmax=1.0))
        for i, style in enumerate(ds.styles):
            centre = ds.style_actions[:, i].mean(axis=0)
            ax.scatter(*centre, marker=markers.get(style, "o"), s=120, facecolors="none", edgecolors="red", lw=1.5,
                       label=style)
        ax.set(title=f"{title}: {100 * share:.0f}% inconsistent", xlabel="steering (+ left)",
               xlim=(-1.05, 1.05), ylim=(-1.05, 1.05))
    axes[0].set_ylabel("acceleration (+ throttle)")
    axes[0].legend(fontsize=7, loc="center left", title="styles (red)", title_fontsize=7)


def plot_bins_sweep(rows: list[dict[str, Any]], axes=None):
    """Success and inconsistent-action rate against the number of bins, one line per head."""
    import matplotlib.pyplot as plt

    if axes is None:
        _, axes = plt.subplots(1, 2, figsize=(10, 3.4))
    for kind, colour in (("factorized", "tab:orange"), ("autoregressive", "tab:blue")):
        mine = [r for r in rows if r["head"] == kind]
        xs = [r["n_bins"] for r in mine]
        axes[0].plot(xs, [100 * r["success"] for r in mine], "o-", color=colour, label=kind)
        if all("inconsistent" in r for r in mine):
            axes[1].plot(xs, [100 * r["inconsistent"] for r in mine], "o-", color=colour, label=kind)
    axes[0].set(xlabel="bins per dimension", ylabel="success (%)", ylim=(-5, 105), title="success")
    axes[1].set(xlabel="bins per dimension", ylabel="inconsistent actions (%)", ylim=(-5, 105),
                title="inconsistent actions at the decision states")
    for ax in axes:
        ax.set_xscale("log", base=2)
        ax.set_xticks(sorted({r["n_bins"] for r in rows}), [str(n) for n in sorted({r["n_bins"] for r in rows})])
        ax.legend(fontsize=8)
    return axes


__all__ = ["mixture_density", "plot_bins_sweep", "plot_joint_histograms", "plot_mixture"]
