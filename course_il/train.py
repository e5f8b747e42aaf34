"""Behavior cloning end to end: demonstrations in, trained policy out.

The training loop itself is an exercise (``fit`` in notebook 01) and the loss
is a plug-in too, so this module only wires them up: it collects the
demonstrations, builds the network, seeds everything, and calls the ``fit`` and
``loss_fn`` it is given (the reference solutions, or a student's). Later
notebooks reuse it with their own losses and policy heads.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from course_il.data import Dataset, collect_demos
from course_il.experts import Demonstrators
from course_il.policies import policy_for_env


@dataclass
class TrainedPolicy:
    policy: torch.nn.Module
    demos: Dataset
    losses: list[float]


def train_bc(
    env_id: str,
    demonstrators: Demonstrators | str | dict[str, float],
    fit: Callable,
    loss_fn: Callable,
    *,
    n_demos: int,
    n_steps: int,
    seed: int = 0,
    hidden: int = 64,
    depth: int = 2,
    batch_size: int = 256,
    lr: float = 1e-3,
) -> TrainedPolicy:
    """Collect ``n_demos`` episodes of ``demonstrators`` and train a policy on them.

    ``seed`` fixes the demonstrations, the network's initialisation and the
    minibatches (``fit`` gets a ``torch.Generator`` seeded with it), so the same
    arguments give the same policy: an ``MLPPolicy(hidden, depth)``.
    """
    demos = collect_demos(env_id, demonstrators, n_demos, seed=seed, progress=False)
    policy = policy_for_env(env_id, hidden=hidden, depth=depth, seed=seed)
    generator = torch.Generator().manual_seed(seed)
    losses = fit(policy, loss_fn, demos, n_steps, batch_size, lr, generator)
    return TrainedPolicy(policy, demos, list(losses))
