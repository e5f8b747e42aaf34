"""Networks and the wrappers that turn them into agents.

The policy *heads* of the later notebooks (GMM, autoregressive, diffusion) take
the exercise functions as plug-ins; notebook 01 needs only the deterministic
MLP policy, ``a = pi_theta(s)``.

Every head module (``mlp``, ``gmm``, ``autoregressive``, ``diffusion``, ``flow``)
exports one factory of the same shape, ``make_policy(ex, obs_dim, act_dim, recipe,
seed=0, **kw)``: the head the recipe describes, with the exercise functions of
``ex`` (a notebook's, loaded by ``course_il.exercises.load``) as plug-ins, its
weights drawn from ``seed``. Beside it are the head's recipe type (``GMMRecipe``,
``BinnedRecipe``, ``DiffusionRecipe``; the MLP and flow heads read the plain
``Recipe``'s sizes) and its loss for ``train_loop`` (``nll_loss``,
``diffusion_bc_loss``, ``flow_bc_loss``; the MLP's is notebook 01's ``mse_bc_loss``).
"""

from course_il.policies.mlp import MLP, MLPPolicy, TorchAgent, policy_for_env
from course_il.policies.autoregressive import AutoregressivePolicy, FactorizedPolicy  # noqa: E402  (notebook 03)
from course_il.policies.diffusion import DiffusionPolicy, EpsNet  # noqa: E402  (notebook 04)
from course_il.policies.discrete import DiscreteMLPPolicy, TabularPolicy  # noqa: E402  (notebooks 05, 06)

__all__ = ["MLP", "MLPPolicy", "TorchAgent", "policy_for_env"]
