"""Train and evaluate notebook 07's heads on PushT with the notebooks' exercise functions.

The runs notebook 07 makes once and ``course-il reproduce`` repeats over the training seeds
(``course_il.experiments.pusht``, claim C8-PushT):

- :func:`make_env`: PushT with keypoint observations; :class:`ExpertAgent`: the scripted expert as a
  batched agent; :func:`collect`: a recipe's demonstrations, in lockstep.
- :func:`train_head`: one head (``HEADS``: MSE, GMM and diffusion, one step and on chunks, and flow matching on
  chunks; the mixture on chunks chooses its K by held-out NLL, :func:`select_components`)
  trained with ``train_loop`` on notebook 07's chunk pairs and wrapped in its receding-horizon executor
  (one-step heads are chunks with To = Tp = Ta = 1; the chunked heads denoise with a 1-D temporal U-Net);
  :func:`steps_of`: how many Adam steps a head trains for.
- :func:`coverage_run`: an agent's seeded, batched evaluation, per episode its maximum and final coverage;
  :func:`mean_ci`: a mean coverage with its 95 % interval.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import torch

from course_il.policies.chunked import PushTRecipe

ENV_ID = "course_il/PushT-v0"
HEADS = PushTRecipe.HEADS
"""every head :func:`train_head` knows; a recipe's ``heads`` picks which run, its ``first_seed_only`` which of
them run on its first training seed only (the full profile: the chunked head, about 2 of 7 CPU minutes per seed)"""


def make_env(render_mode: str | None = None):
    """PushT with keypoint observations (18 numbers: the agent's xy and the T's 8 corners)."""
    import gymnasium as gym

    return gym.make(ENV_ID, obs_type="keypoints", render_mode=render_mode)


class ExpertAgent:
    """The scripted expert as a batched agent (deterministic: ``reset`` does nothing)."""

    def __init__(self, style: str) -> None:
        from course_il.experts.pusht import PushTExpert

        self.expert = PushTExpert(make_env(), style)

    def reset(self, seed: int | None = None) -> None:
        pass

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        return self.expert.label(obs)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.expert.label(obs)


def collect(r, seed: int):
    """``r.n_demos`` expert episodes of the mix ``r.demos`` from the collection seed ``seed``: a ``Dataset``.

    Episode ``i`` starts from ``episode_seed(seed, i)``; the styles take consecutive blocks of episodes in
    proportion to their weights (half cw, then half ccw for "many"), each block played in lockstep.
    """
    from course_il.data import Dataset
    from course_il.experts import mixes
    from course_il.rollout import episode_seed, rollout_batch

    mix = mixes(ENV_ID)[r.demos]
    weights = dict(mix.weights)
    counts = np.floor(np.array(list(weights.values())) / sum(weights.values()) * r.n_demos).astype(int)
    counts[0] += r.n_demos - counts.sum()
    trajectories, first = [], 0
    for style, n in zip(weights, counts):
        seeds = [episode_seed(seed, i) for i in range(first, first + int(n))]
        for t in rollout_batch(make_env, ExpertAgent(style), seeds) if seeds else []:
            t.style = style
            trajectories.append(t)
        first += int(n)
    return Dataset.from_trajectories(trajectories, ENV_ID, mix, seed=seed)


def chunk_of(head: str, r) -> tuple[int, int, int]:
    """(To, Tp, Ta) of a head: one step, or the recipe's chunks."""
    return r.chunk if head.endswith("chunks") else (1, 1, 1)


def on_unet(head: str, r) -> bool:
    """Whether ``head`` denoises with the recipe's U-Net: diffusion and flow matching on chunks, with
    ``chunk_net="unet"``."""
    return head.endswith("chunks") and head.startswith(("diffusion", "flow")) and r.chunk_net == "unet"


def steps_of(head: str, r) -> int:
    """Adam steps a head trains for: the recipe's ``chunk_steps`` for a U-Net on chunks, else ``n_steps``."""
    return r.chunk_steps if on_unet(head, r) else r.n_steps


VALIDATION_EVERY = 10
"""the mixture on chunks holds out every 10th demonstration to choose its K"""


def select_components(demos, r, seed: int, *, chunks: Any, gmm: Any, progress: bool = False) -> tuple[Any, dict]:
    """(policy, selection): the mixture on chunks whose K, among ``r.chunk_components``, has the least
    negative log-likelihood on held-out demonstrations, as a careful user would choose it.

    With several candidates, every :data:`VALIDATION_EVERY`-th episode of ``demos`` is held out; each K is
    trained on the others with the mixture head's budget (``n_steps`` at ``gmm_lr``, weights and batches from
    ``seed``) and scored by its mean NLL per chunk on the held-out pairs; the winner is then trained again on
    every demonstration, as the other heads are. With one candidate it is trained on every demonstration
    directly. ``selection``: ``{"K": k, "val_nll": {K: nll}}`` (empty ``val_nll`` for one candidate).
    """
    from course_il.policies.chunked import chunk_dataset
    from course_il.policies.gmm import make_policy, nll_loss
    from course_il.train import train_loop

    to, tp, _ = r.chunk

    def train_k(k: int, data):
        x, y = data.tensors()
        policy = make_policy(gmm, x.shape[1], y.shape[1], r.replace(n_components=k), seed, actions=y)
        train_loop(policy, nll_loss, data, r.n_steps, r.batch_size, r.gmm_lr, torch.Generator().manual_seed(seed),
                   progress=progress)
        return policy

    scores: dict[int, float] = {}
    if len(r.chunk_components) > 1:
        held = np.arange(demos.n_episodes) % VALIDATION_EVERY == VALIDATION_EVERY - 1
        if held.all() or not held.any():
            raise ValueError(f"choosing K needs at least {VALIDATION_EVERY} demonstrations, got {demos.n_episodes}")
        train = chunk_dataset(demos.subset(np.flatnonzero(~held)), to, tp, chunk_fn=chunks.chunk_demos)
        val = chunk_dataset(demos.subset(np.flatnonzero(held)), to, tp, chunk_fn=chunks.chunk_demos)
        for k in r.chunk_components:
            policy = train_k(k, train).eval()
            with torch.no_grad():
                scores[k] = float(nll_loss(policy, *val.tensors()))
    best = min(scores, key=scores.get) if scores else r.chunk_components[0]
    return train_k(best, chunk_dataset(demos, to, tp, chunk_fn=chunks.chunk_demos)), {"K": best, "val_nll": scores}


def train_head(head: str, demos, r, seed: int, *, chunks: Any, diffusion: Any = None, gmm: Any = None,
               mse_loss: Any = None, flow: Any = None, progress: bool = False) -> tuple[Any, Any, list[float], float]:
    """(policy, agent, losses, training seconds) of one head on ``demos``.

    ``chunks``: notebook 07's functions (``chunk_demos``, ``receding_horizon_step``); ``diffusion``:
    notebook 04's (for the diffusion heads); ``gmm``: notebook 02's (for ``GMM``); ``mse_loss``:
    ``mse_bc_loss(policy, obs, act)`` (notebook 01's) for the MSE heads; ``flow``: notebook 07's
    ``flow_matching_loss`` and ``flow_sample`` (for ``flow matching, chunks``).

    The heads on chunks denoise with the recipe's ``chunk_net``: with "unet" a :class:`ChunkUNet`
    trained for ``chunk_steps`` at ``chunk_lr`` (warm-up, cosine decay, the moving average ``chunk_ema``
    of its weights), else the one-step heads' MLP and budget. ``MSE, chunks`` is the MSE head's MLP over
    the chunk; ``GMM, chunks`` the mixture of the K chosen by :func:`select_components` (the policy's
    ``selection``: the K and every candidate's held-out NLL).
    """
    from course_il.policies.chunked import ChunkedAgent, chunk_dataset
    from course_il.train import train_loop

    to, tp, ta = chunk_of(head, r)
    data = chunk_dataset(demos, to, tp, chunk_fn=chunks.chunk_demos)
    x, y = data.tensors()
    generator = torch.Generator().manual_seed(seed)
    act_kwargs: dict[str, Any] = {}
    t0 = time.perf_counter()
    if head in ("MSE", "MSE, chunks"):
        from course_il.policies.mlp import make_policy

        policy = make_policy(None, x.shape[1], y.shape[1], r, seed, tanh=False)
        losses = train_loop(policy, mse_loss, data, r.n_steps, r.batch_size, r.mse_lr, generator, progress=progress)
    elif head == "GMM":
        from course_il.policies.gmm import make_policy, nll_loss

        policy = make_policy(gmm, x.shape[1], y.shape[1], r, seed, actions=y)
        losses = train_loop(policy, nll_loss, data, r.n_steps, r.batch_size, r.gmm_lr, generator, progress=progress)
    elif head == "GMM, chunks":
        from course_il.policies.gmm import nll_loss

        policy, selection = select_components(demos, r, seed, chunks=chunks, gmm=gmm, progress=progress)
        policy.selection = selection
        with torch.no_grad():
            losses = [float(nll_loss(policy.eval(), x, y))]
    elif head.startswith(("diffusion", "flow")):
        unet = on_unet(head, r)
        budget = dict(lr=r.chunk_lr, warmup=r.chunk_warmup, ema=r.chunk_ema) if unet else \
            dict(lr=r.lr, warmup=0, ema=r.ema)
        sized = r.replace(hidden=r.diffusion_hidden) if r.diffusion_hidden else r
        if head.startswith("diffusion"):
            from course_il.policies.diffusion import DiffusionPolicy, diffusion_bc_loss, make_policy

            if unet:
                policy = DiffusionPolicy(_unet(r, x.shape[1], y.shape[1], tp, seed), diffusion.cosine_beta_schedule(r.T),
                                         loss_fn=diffusion.diffusion_loss, ddpm_sample=diffusion.ddpm_sample,
                                         ddim_sample=diffusion.ddim_sample, seed=seed, ddim_steps=r.ddim_steps,
                                         ddim_eta=r.ddim_eta, clip_denoised=r.clip_denoised)
            else:
                policy = make_policy(diffusion, x.shape[1], y.shape[1], sized, seed)
            loss_fn = diffusion_bc_loss
            act_kwargs = {"sampler": "ddim", "n_steps": r.ddim_steps}
        else:
            from course_il.policies.flow import FlowPolicy, TimeScaled, flow_bc_loss, make_policy

            if flow is None:
                raise ValueError(f"{head!r} needs flow=: notebook 07's flow_matching_loss and flow_sample")
            if unet:
                policy = FlowPolicy(TimeScaled(_unet(r, x.shape[1], y.shape[1], tp, seed)),
                                    loss_fn=flow.flow_matching_loss, sample_fn=flow.flow_sample, n_steps=r.ddim_steps,
                                    seed=seed)
            else:
                policy = make_policy(flow, x.shape[1], y.shape[1], sized, seed)
            loss_fn = flow_bc_loss
        policy.normalize_to(y)
        losses = train_loop(policy, loss_fn, data, steps_of(head, r), r.batch_size, budget["lr"], generator,
                            warmup=budget["warmup"], ema=budget["ema"], progress=progress)
    else:
        raise ValueError(f"unknown head {head!r}; heads: {', '.join(HEADS)}")
    seconds = time.perf_counter() - t0
    agent = ChunkedAgent(policy, to, tp, ta, step_fn=chunks.receding_horizon_step, act_dim=y.shape[1] // tp,
                         seed=seed + 1, **act_kwargs)
    return policy, agent, [float(v) for v in losses], seconds


def _unet(r, obs_dim: int, act_dim: int, horizon: int, seed: int):
    """A :class:`ChunkUNet` of the recipe's ``unet_channels``, its weights drawn from ``seed`` (torch's global
    RNG untouched)."""
    from course_il.policies.unet import ChunkUNet

    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return ChunkUNet(obs_dim, act_dim, horizon, channels=r.unet_channels)


def coverage_run(agent: Any, seed: int, n_eval: int, *, keep: bool = False) -> dict:
    """Evaluate an agent on ``n_eval`` seeded episodes (batched): the record of
    :func:`course_il.train_heads.evaluate_run` (successes, modes, ms per action, ...) with per-episode max and
    final coverage and the plans per step; ``keep``: the ``EvalResult`` too (``"result"``)."""
    from course_il.train_heads import evaluate_run

    run, res = evaluate_run(make_env(), agent, seed, n_eval)
    steps = sum(len(t) for t in res.trajectories)
    run.update(max_coverage=[float(t.final_info["max_coverage"]) for t in res.trajectories],
               final_coverage=[float(t.final_info["coverage"]) for t in res.trajectories],
               plans_per_step=getattr(agent, "n_plans", 0) / max(1, steps))
    if keep:
        run["result"] = res
    return run


def mean_ci(values: Any) -> tuple[float, float, float]:
    """(mean, low, high): the mean of coverages ``values`` with a 95 % normal interval (1.96 standard errors),
    clipped to [0, 1] where coverage lives."""
    v = np.asarray(values, dtype=np.float64)
    half = 1.96 * v.std(ddof=1) / np.sqrt(len(v)) if len(v) > 1 else float("nan")
    return float(v.mean()), float(max(0.0, v.mean() - half)), float(min(1.0, v.mean() + half))


__all__ = ["ENV_ID", "HEADS", "VALIDATION_EVERY", "ExpertAgent", "chunk_of", "collect", "coverage_run", "make_env",
           "mean_ci", "on_unet", "select_components", "steps_of", "train_head"]
