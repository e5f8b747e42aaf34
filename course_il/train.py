"""Behavior cloning end to end: demonstrations in, trained policy out.

Two training loops meet here:

* notebook 01's ``fit`` is an *exercise* (plain Adam, one ``sample_batch`` per
  step, checked step by step against the reference run), so the kit holds no
  copy of it: :func:`train_bc` takes the ``fit`` it is given;
* :func:`train_loop` is the kit's own loop for the later notebooks (Gaussian
  mixtures, binned heads, diffusion, DAgger). It is deliberately another
  algorithm — epochs of shuffled permutations, Adam with a cosine learning-rate
  decay, gradient-norm clipping — so it does not hand out 01's answer (pasted
  in as ``fit`` it fails ``check_fit``; ``tests/kit/test_train.py`` shows it), and a
  later notebook's grade never depends on the student's ``fit``.
  ``docs/exercises.md`` records the decision.

Both have the same call: ``fit(policy, loss_fn, dataset, n_steps, batch_size, lr, generator)``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import nn

from course_il.data import Dataset, collect_demos
from course_il.experts import Demonstrators
from course_il.recipe import Recipe, profile

LossFn = Callable[[nn.Module, torch.Tensor, torch.Tensor], torch.Tensor]
"""``loss_fn(policy, obs (B, O), act (B, D)) -> ()``: the loss of one minibatch."""


@dataclass
class TrainedPolicy:
    policy: nn.Module
    demos: Dataset
    losses: list[float]
    seconds: float = 0.0
    """wall-clock seconds of the training loop (not the data collection)"""


def _minibatches(n: int, batch_size: int, generator: torch.Generator | None):
    """Endless index batches: each epoch a fresh permutation, cut into batches (the last one may be short)."""
    batch_size = min(batch_size, n)
    while True:
        perm = torch.randperm(n, generator=generator)
        for start in range(0, n - batch_size + 1, batch_size):
            yield perm[start:start + batch_size]


def train_loop(
    policy: nn.Module,
    loss_fn: LossFn,
    dataset: Dataset,
    n_steps: int,
    batch_size: int = 256,
    lr: float = 1e-3,
    generator: torch.Generator | None = None,
    *,
    grad_clip: float | None = 1.0,
    warmup: int = 0,
    ema: float | None = None,
    progress: bool = False,
) -> list[float]:
    """Train ``policy`` in place on ``dataset`` for ``n_steps`` minibatches; return each step's loss.

    Minibatches are drawn without replacement, epoch after epoch (a permutation
    from ``generator`` each epoch). Adam's learning rate rises linearly over
    ``warmup`` steps, then decays from ``lr`` to 0 along a cosine; the gradient
    norm is clipped to ``grad_clip`` (``None``: no clipping). ``loss_fn(policy,
    obs (B, O), act (B, D))`` returns a scalar tensor, exactly as for notebook
    01's ``fit``. The same generator seed gives the same run.

    ``ema`` (a decay in (0, 1), e.g. 0.999): keep an exponential moving average
    of the weights, ``w_avg <- d * w_avg + (1 - d) * w`` after every step with
    ``d = min(ema, (1 + step) / (10 + step))`` (the first weights are forgotten
    fast), and leave the *average* in the policy at the end: what evaluation and
    sampling then use, as Diffusion Policy does. ``None``: the last weights.
    """
    for what, v, low in (("n_steps", n_steps, 1), ("batch_size", batch_size, 1), ("warmup", warmup, 0)):
        if isinstance(v, bool) or not isinstance(v, int) or v < low:
            raise ValueError(f"train_loop: {what} must be an integer >= {low}, got {v!r}")
    if isinstance(lr, bool) or not isinstance(lr, (int, float)) or not math.isfinite(lr) or lr < 0:
        raise ValueError(f"train_loop: lr must be a finite number >= 0, got {lr!r}")
    if ema is not None and (isinstance(ema, bool) or not isinstance(ema, (int, float)) or not 0 < ema < 1):
        raise ValueError(f"train_loop: ema must be a decay between 0 and 1 (e.g. 0.999) or None, got {ema!r}")
    obs_all, act_all = dataset.tensors() if hasattr(dataset, "tensors") else (None, None)
    if obs_all is None or len(obs_all) == 0:
        raise ValueError("train_loop: the dataset is empty; collect some demonstrations first")
    params = [p for p in policy.parameters() if p.requires_grad]
    if not params:
        raise ValueError("train_loop: the policy has no trainable parameters")
    optimizer = torch.optim.Adam(params, lr=lr)

    def lr_factor(step: int) -> float:
        if step < warmup:
            return (step + 1) / warmup
        return 0.5 * (1.0 + math.cos(math.pi * (step - warmup) / max(1, n_steps - warmup)))

    schedule = torch.optim.lr_scheduler.LambdaLR(optimizer, lr_factor)
    batches = _minibatches(len(obs_all), batch_size, generator)
    averaged = [p.detach().clone() for p in params] if ema is not None else None
    from tqdm import tqdm

    policy.train()
    losses: list[float] = []
    for _ in tqdm(range(n_steps), desc="train", unit="step", disable=not progress, leave=False):
        idx = next(batches)
        loss = loss_fn(policy, obs_all[idx], act_all[idx])
        if not isinstance(loss, torch.Tensor) or loss.numel() != 1:
            raise TypeError(f"train_loop: loss_fn must return a scalar tensor, got {type(loss).__name__}"
                            + (f" of shape {tuple(loss.shape)}" if isinstance(loss, torch.Tensor) else ""))
        value = float(loss.detach())
        if not math.isfinite(value):
            raise FloatingPointError(f"train_loop: the loss became {value} at step {len(losses)}; "
                                     "check the loss function (a log of 0? a division by a tiny std?) or lower lr")
        optimizer.zero_grad(set_to_none=True)
        loss.reshape(()).backward()
        if grad_clip is not None:
            nn.utils.clip_grad_norm_(params, grad_clip)
        optimizer.step()
        schedule.step()
        if averaged is not None:
            decay = min(float(ema), (1 + len(losses)) / (10 + len(losses)))
            with torch.no_grad():
                for a, p in zip(averaged, params):
                    a.lerp_(p, 1.0 - decay)
        losses.append(value)
    if averaged is not None:
        with torch.no_grad():
            for p, a in zip(params, averaged):
                p.copy_(a)
    policy.eval()
    return losses


def train_bc(
    env_id: str,
    demonstrators: Demonstrators | str | dict[str, float],
    fit: Callable,
    loss_fn: LossFn,
    recipe: Recipe | None = None,
    *,
    seed: int = 0,
    make_policy: Callable[[int, int, Recipe], nn.Module] | None = None,
    demos: Dataset | None = None,
    **changes,
) -> TrainedPolicy:
    """Collect ``recipe.n_demos`` episodes of ``demonstrators`` and train a policy on them.

    ``fit`` is the training loop: :func:`train_loop` (the kit's) or notebook
    01's exercise, called as ``fit(policy, loss_fn, demos, n_steps, batch_size,
    lr, generator)``. ``recipe`` defaults to :func:`course_il.recipe.profile`;
    keyword ``changes`` (``hidden=256``, ``n_demos=20``) go through
    ``recipe.replace`` and are validated like the recipe. ``make_policy(obs_dim,
    act_dim, recipe)`` builds the network (default: ``MLPPolicy(hidden,
    depth)``). ``demos`` skips the collection and trains on the given dataset.

    ``seed`` fixes the demonstrations, the network's initialisation and the
    minibatches (``fit`` gets a ``torch.Generator`` seeded with it), so the same
    arguments give the same policy.
    """
    from course_il.policies import policy_for_env

    recipe = (recipe or profile()).replace(**changes) if changes else (recipe or profile())
    if demos is None:
        demos = collect_demos(env_id, demonstrators, recipe.n_demos, seed=seed, progress=False)
    if make_policy is None:
        policy = policy_for_env(env_id, hidden=recipe.hidden, depth=recipe.depth, seed=seed)
    else:
        obs_dim, act_dim = int(demos.obs.shape[1]), (1 if demos.act.ndim == 1 else int(demos.act.shape[1]))
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            policy = make_policy(obs_dim, act_dim, recipe)
    generator = torch.Generator().manual_seed(seed)
    t0 = time.perf_counter()
    losses = fit(policy, loss_fn, demos, recipe.n_steps, recipe.batch_size, recipe.lr, generator)
    return TrainedPolicy(policy, demos, [float(x) for x in losses], time.perf_counter() - t0)


__all__ = ["LossFn", "TrainedPolicy", "train_bc", "train_loop"]
