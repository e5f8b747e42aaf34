"""Networks and the wrappers that turn them into agents.

The policy *heads* of the later notebooks (GMM, autoregressive, diffusion) take
the exercise functions as plug-ins; notebook 01 needs only the deterministic
MLP policy, ``a = pi_theta(s)``.
"""

from course_il.policies.mlp import MLP, MLPPolicy, TorchAgent, policy_for_env
from course_il.policies.autoregressive import AutoregressivePolicy, FactorizedPolicy  # noqa: E402  (notebook 03)
from course_il.policies.diffusion import DiffusionPolicy, EpsNet  # noqa: E402  (notebook 04)
from course_il.policies.discrete import DiscreteMLPPolicy, TabularPolicy  # noqa: E402  (notebooks 05, 06)

__all__ = ["MLP", "MLPPolicy", "TorchAgent", "policy_for_env"]
