"""Wrong answers to notebook 01 (behaviour cloning), each a cell written out with a mistake (``wrong/__init__.py``)."""

from __future__ import annotations

from functools import partial

from autograder import checks_01
from wrong.build import Wrong, edit, solution_path, written

NOTEBOOK = "01_behavior_cloning"
SOLUTION, CHECKS = solution_path(NOTEBOOK), checks_01.CHECKS
UNITS = ("mse_bc_loss", "fit")
MINIMUM, NEIGHBOURS = 3, True
RIGHT: dict[str, dict[str, str]] = {}


_loss = written("mse_bc_loss", "import torch\n\ndef mse_bc_loss(policy, obs, act):\n")
_fit = written("fit", "import torch\n\ndef fit(policy, loss_fn, dataset, n_steps, batch_size=256, lr=1e-3, generator=None):\n")


_GOOD_LOOP = """\
    optimizer = torch.optim.Adam(policy.parameters(), lr=lr)
    losses = []
    for _ in range(n_steps):
        obs, act = dataset.sample_batch(batch_size, generator)
        loss = loss_fn(policy, obs, act)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    return losses
"""


_loop = partial(edit, _GOOD_LOOP)  # _GOOD_LOOP with old=new edits


CORPUS: tuple[Wrong, ...] = (
    # ---------------------------------------------------------------- mse_bc_loss
    _loss("mean_over_all_elements", "averaged over all B*D elements",
          "    return torch.nn.functional.mse_loss(policy(obs), act)\n"),
    _loss("sum_over_batch", "summed over the batch",
          "    return ((policy(obs) - act) ** 2).sum()\n"),
    _loss("wrong_axis", "wrong axes",
          "    return ((policy(obs) - act) ** 2).sum(dim=0).mean()\n"),
    _loss("detached", "not connected to the policy's parameters",
          "    pred = policy(obs).detach()\n    return ((pred - act) ** 2).sum(dim=-1).mean()\n"),
    _loss("numpy_round_trip", "not connected to the policy's parameters",
          "    err = (policy(obs).detach().numpy() - act.numpy()) ** 2\n"
          "    return torch.tensor(err.sum(axis=-1).mean())\n"),
    _loss("item", "did you call .item()",
          "    return ((policy(obs) - act) ** 2).sum(dim=-1).mean().item()\n"),
    _loss("per_sample", "one loss per sample",
          "    return ((policy(obs) - act) ** 2).sum(dim=-1)\n"),
    _loss("half_factor", "without a factor 1/2",
          "    return 0.5 * ((policy(obs) - act) ** 2).sum(dim=-1).mean()\n"),
    _loss("not_squared", "wrong value",
          "    return (policy(obs) - act).abs().sum(dim=-1).mean()\n"),
    _loss("squeeze_breaks_d1", "one_action_dim case",
          "    pred = policy(obs).squeeze()\n    return ((pred - act) ** 2).sum(dim=-1).mean()\n"),
    _loss("in_place_on_act", "changed its inputs",
          "    act -= policy(obs)\n    return (act ** 2).sum(dim=-1).mean()\n"),
    _loss("constant_with_grad", "not connected to the policy's parameters",
          "    value = ((policy(obs) - act) ** 2).sum(dim=-1).mean().item()\n"
          "    return torch.tensor(value, requires_grad=True)\n"),
    # ---------------------------------------------------------------- fit
    _fit("never_steps", "parameters did not change", _loop(**{"optimizer.step()": "pass"})),
    _fit("no_zero_grad", "gradients accumulate", _loop(**{"optimizer.zero_grad()": "pass"})),
    _fit("ignores_generator", "pass the generator",
         _loop(**{"dataset.sample_batch(batch_size, generator)": "dataset.sample_batch(batch_size, torch.Generator())"})),
    _fit("ignores_loss_fn", "call the loss_fn",
         _loop(**{"loss_fn(policy, obs, act)": "((policy(obs) - act) ** 2).sum(dim=-1).mean()"})),
    _fit("returns_tensors", "autograd graph alive", _loop(**{"losses.append(loss.item())": "losses.append(loss)"})),
    # a detached tensor keeps no graph: the hint must not claim it does
    _fit("returns_detached_tensors", "a detached tensor holds no graph",
         _loop(**{"losses.append(loss.item())": "losses.append(loss.detach())"})),
    _fit("optimizer_in_loop", "created anew in each step",
         _loop(**{"    optimizer = torch.optim.Adam(policy.parameters(), lr=lr)\n": "",
                  "        obs, act =": "        optimizer = torch.optim.Adam(policy.parameters(), lr=lr)\n        obs, act ="})),
    _fit("ignores_lr", "with lr=0", _loop(**{"lr=lr)": "lr=1e-2)"})),
    _fit("hard_coded_batch_size", "batch_size samples",
         _loop(**{"sample_batch(batch_size,": "sample_batch(16,"})),
    _fit("sgd_instead_of_adam", "leave the reference run",
         _loop(**{"torch.optim.Adam(policy.parameters(), lr=lr)": "torch.optim.SGD(policy.parameters(), lr=lr)"})),
    _fit("gradient_ascent", "climbs the loss",
         _loop(**{"loss.backward()": "(-loss).backward()"})),
    _fit("one_batch_only", "one minibatch per step",
         _loop(**{"    for _ in range(n_steps):\n        obs, act = dataset.sample_batch(batch_size, generator)\n":
                  "    obs, act = dataset.sample_batch(batch_size, generator)\n    for _ in range(n_steps):\n"})),
    _fit("off_by_one", "one loss per gradient step", _loop(**{"range(n_steps)": "range(n_steps - 1)"})),
    _fit("returns_numpy", "must return a list", _loop(**{"return losses": "import numpy as np\n    return np.array(losses)"})),
    _fit("loss_after_step", "leave the reference run",
         _loop(**{"losses.append(loss.item())": "losses.append(loss_fn(policy, obs, act).item())"})),
)
