"""The MLP backbone and the deterministic policy of behavior cloning."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from torch import nn


class MLP(nn.Module):
    """``depth`` hidden layers of ``hidden`` units with ReLU: (B, in_dim) -> (B, out_dim)."""

    def __init__(self, in_dim: int, out_dim: int, hidden: int = 64, depth: int = 2):
        super().__init__()
        if in_dim < 1 or out_dim < 1 or hidden < 1 or depth < 0:
            raise ValueError(
                f"MLP needs positive sizes, got in_dim={in_dim}, out_dim={out_dim}, hidden={hidden}, depth={depth}"
            )
        layers: list[nn.Module] = []
        width = in_dim
        for _ in range(depth):
            layers += [nn.Linear(width, hidden), nn.ReLU()]
            width = hidden
        layers.append(nn.Linear(width, out_dim))
        self.net = nn.Sequential(*layers)
        self.in_dim, self.out_dim = in_dim, out_dim

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class MLPPolicy(nn.Module):
    """Deterministic policy ``pi_theta(s)``: obs (B, O) -> act (B, D) in [-1, 1] (tanh output).

    The tanh keeps actions inside the action box the environments expect; a
    mean of two modes stays a mean, so the output layer does not change the
    lecture's point.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: int = 64, depth: int = 2):
        super().__init__()
        self.body = MLP(obs_dim, act_dim, hidden, depth)
        self.obs_dim, self.act_dim, self.hidden, self.depth = obs_dim, act_dim, hidden, depth

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            raise ValueError(f"MLPPolicy expects obs of shape (B, {self.obs_dim}), got {tuple(obs.shape)}")
        return torch.tanh(self.body(obs))  # (B, D)


def policy_for_env(env_id: str, hidden: int = 64, depth: int = 2, seed: int | None = None) -> MLPPolicy:
    """An ``MLPPolicy`` sized for a continuous-action environment, initialised from ``seed``."""
    env = gym.make(env_id)
    if not isinstance(env.action_space, gym.spaces.Box):
        raise ValueError(f"{env_id} has a {type(env.action_space).__name__} action space; MLPPolicy needs a Box")
    obs_dim = int(np.prod(env.observation_space.shape))
    act_dim = int(np.prod(env.action_space.shape))
    env.close()
    if seed is not None:
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            return MLPPolicy(obs_dim, act_dim, hidden, depth)
    return MLPPolicy(obs_dim, act_dim, hidden, depth)


class TorchAgent:
    """Wraps a policy network ``(B, O) -> (B, D)`` as an agent: ``act(obs (O,)) -> act (D,)`` numpy."""

    def __init__(self, policy: nn.Module):
        self.policy = policy

    def reset(self, seed: int | None = None) -> None:  # deterministic policies keep no episode state
        pass

    @torch.no_grad()
    def act(self, obs: np.ndarray) -> np.ndarray:
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32)).reshape(1, -1)
        self.policy.eval()
        return self.policy(x)[0].numpy().astype(np.float32)

    @torch.no_grad()
    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """obs (B, O) -> act (B, D)."""
        self.policy.eval()
        return self.policy(torch.as_tensor(np.asarray(obs, dtype=np.float32))).numpy()
