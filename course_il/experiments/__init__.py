"""The lecture's experiments, one module per notebook, run by ``course-il reproduce``.

Each module exposes ``EXPERIMENTS = {name: (fn, claim_ids)}`` and ``GOALS =
{claim_id: goal}``; ``fn(ctx: course_il.reproduce.Context) -> list[Claim]``
trains on its head's training seeds and evaluates in batches, all with one loop
(:func:`course_il.train_heads.train_and_evaluate`; PushT's heads with
:mod:`course_il.pusht_heads`), pools the seeds with
:func:`course_il.evaluate.pooled` and adds its section (and heads-table rows) to
the report. A module joins the run by its name in ``MODULES``, in the order of
the notebooks.
"""

from __future__ import annotations

import importlib
from types import ModuleType

MODULES = (
    "bc",  # 01: MSE behavior cloning averages the modes (C1, C1b, C1-Highway)
    "gmm",  # 02: Gaussian-mixture heads by maximum likelihood (C2-GMM, C2-GMM-Highway)
    "autoregressive",  # 03: binned heads, autoregressive vs factorized (C4, C4-Obstacle)
    "diffusion",  # 04: diffusion policies, DDPM vs DDIM, diffusion vs the mixture (C2-diffusion, C3)
    "dagger",  # 05/06: compounding errors, DAgger and expert intervention (C5, C6, C7)
    "pusht",  # 07: a diffusion policy on PushT beside MSE and GMM, one step and chunks (C8-PushT)
)


def modules() -> list[ModuleType]:
    return [importlib.import_module(f"course_il.experiments.{name}") for name in MODULES]
