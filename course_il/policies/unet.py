"""A 1-D temporal U-Net over action chunks: the ε-network of Diffusion Policy, sized for a laptop CPU.

Chi et al. (2023) denoise a whole chunk of ``Tp`` actions at once with a
convolutional U-Net along the chunk's time axis, conditioned on the observation
history and the diffusion timestep by FiLM (Perez et al. 2018: each residual
block's features are scaled and shifted by a linear map of the condition). The
convolutions see neighbouring actions of the chunk together, so a chunk comes
out smooth and consistent; an MLP over the flattened chunk has to learn that
from scratch.

:class:`ChunkUNet` has the interface of the kit's :class:`EpsNet`, so it drops into
:class:`~course_il.policies.diffusion.DiffusionPolicy` (and flow matching's
velocity field) unchanged: ``net(obs (B, To * O), x_t (B, Tp * A), t (B,)) ->
(B, Tp * A)``, the chunk flattened step by step as ``chunk_demos`` makes it.
It holds no answer: the schedule, the loss and the samplers stay the
student's plug-ins.

Shape of the network (``channels = (c0, c1, c2)``, the default ``(64, 128, 256)``
as in the issue, Diffusion Policy's ``(256, 512, 1024)`` scaled down)::

    x (B, A, Tp) ─ level 0: 2 FiLM blocks, c0 ──────────────────── skip ─┐
        ↓ stride-2 conv (Tp/2)                                            │
      level 1: 2 FiLM blocks, c1 ─────────────────────── skip ─┐         │
        ↓ stride-2 conv (Tp/4)                                  │         │
      level 2: 2 FiLM blocks, c2 → middle: 2 FiLM blocks, c2    │         │
        ↑ transposed conv (Tp/2), concat ───────────────────────┘         │
      2 FiLM blocks → c1                                                  │
        ↑ transposed conv (Tp), concat ───────────────────────────────────┘
      2 FiLM blocks → c0 → conv block → 1x1 conv → ε (B, A, Tp)

Each FiLM block is conv → GroupNorm → Mish, then ``scale * h + shift`` from the
condition, then conv → GroupNorm → Mish, plus a residual (a 1x1 conv where the
channels change). The condition is ``[MLP(sinusoid(t)), obs]``. ``Tp`` must be
divisible by ``2 ** (len(channels) - 1)``. Unlike Chi et al.'s reference code,
the highest-resolution features also reach the decoder through a skip.
"""

from __future__ import annotations

import torch
from torch import nn

from course_il.policies.diffusion import TimestepEmbedding


def _groups(channels: int, groups: int) -> int:
    """The largest divisor of ``channels`` not above ``groups`` (GroupNorm needs one)."""
    return max(g for g in range(1, min(groups, channels) + 1) if channels % g == 0)


class ConvBlock(nn.Sequential):
    """Conv1d (same length) -> GroupNorm -> Mish: (B, C_in, L) -> (B, C_out, L)."""

    def __init__(self, c_in: int, c_out: int, kernel: int, groups: int = 8):
        super().__init__(nn.Conv1d(c_in, c_out, kernel, padding=kernel // 2), nn.GroupNorm(_groups(c_out, groups), c_out),
                         nn.Mish())


class FiLMBlock(nn.Module):
    """A residual block whose features are scaled and shifted by the condition (FiLM).

    x (B, C_in, L), cond (B, cond_dim) -> (B, C_out, L).
    """

    def __init__(self, c_in: int, c_out: int, cond_dim: int, kernel: int = 5, groups: int = 8):
        super().__init__()
        self.conv1 = ConvBlock(c_in, c_out, kernel, groups)
        self.conv2 = ConvBlock(c_out, c_out, kernel, groups)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * c_out))
        self.skip = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        h = self.conv1(x)
        scale, shift = self.film(cond)[:, :, None].chunk(2, dim=1)  # (B, C_out, 1) each
        return self.conv2(scale * h + shift) + self.skip(x)


class ChunkUNet(nn.Module):
    """``ε_θ(obs, a_t, t)`` over an action chunk, as a 1-D temporal U-Net with FiLM conditioning.

    Args:
        obs_dim: the flattened observation history, ``To * O``.
        act_dim: the flattened chunk, ``Tp * A``.
        horizon: ``Tp``, the chunk's length (``act_dim`` must be a multiple of it).
        channels: features per level; ``Tp`` must be divisible by ``2 ** (len(channels) - 1)``.
        kernel: the convolutions' width along the chunk (odd).
        t_dim: the timestep embedding's width.
    """

    def __init__(self, obs_dim: int, act_dim: int, horizon: int, channels: tuple[int, ...] = (64, 128, 256),
                 kernel: int = 5, groups: int = 8, t_dim: int = 64):
        super().__init__()
        channels = tuple(int(c) for c in channels)
        if min(obs_dim, act_dim, horizon, kernel, t_dim, *channels, 1) < 1 or not channels:
            raise ValueError(f"ChunkUNet needs positive sizes, got obs_dim={obs_dim}, act_dim={act_dim}, "
                             f"horizon={horizon}, channels={channels}, kernel={kernel}, t_dim={t_dim}")
        if act_dim % horizon:
            raise ValueError(f"ChunkUNet: act_dim={act_dim} is not a whole number of actions of a {horizon}-step "
                             "chunk (act_dim must be Tp * A)")
        if horizon % 2 ** (len(channels) - 1):
            raise ValueError(f"ChunkUNet: a chunk of Tp={horizon} steps cannot be halved {len(channels) - 1} times "
                             f"for {len(channels)} levels; use Tp divisible by {2 ** (len(channels) - 1)} or fewer "
                             "levels")
        if kernel % 2 == 0:
            raise ValueError(f"ChunkUNet: kernel must be odd (same-length convolutions), got {kernel}")
        self.obs_dim, self.act_dim, self.horizon = int(obs_dim), int(act_dim), int(horizon)
        self.step_dim = act_dim // horizon
        self.t_embed = nn.Sequential(TimestepEmbedding(t_dim), nn.Linear(t_dim, 4 * t_dim), nn.Mish(),
                                     nn.Linear(4 * t_dim, t_dim))
        cond = t_dim + obs_dim
        self.down = nn.ModuleList()
        c_prev = self.step_dim
        for i, c in enumerate(channels):
            self.down.append(nn.ModuleList([FiLMBlock(c_prev, c, cond, kernel, groups), FiLMBlock(c, c, cond, kernel, groups),
                                            nn.Conv1d(c, c, 3, stride=2, padding=1) if i < len(channels) - 1
                                            else nn.Identity()]))
            c_prev = c
        self.middle = nn.ModuleList([FiLMBlock(c_prev, c_prev, cond, kernel, groups),
                                     FiLMBlock(c_prev, c_prev, cond, kernel, groups)])
        self.up = nn.ModuleList()
        for i in reversed(range(len(channels) - 1)):  # from the level below back to level i
            c_below, c = channels[i + 1], channels[i]
            self.up.append(nn.ModuleList([nn.ConvTranspose1d(c_below, c_below, 4, stride=2, padding=1),
                                          FiLMBlock(c_below + c, c, cond, kernel, groups),
                                          FiLMBlock(c, c, cond, kernel, groups)]))
        self.head = nn.Sequential(ConvBlock(channels[0], channels[0], kernel, groups), nn.Conv1d(channels[0], self.step_dim, 1))

    def forward(self, obs: torch.Tensor, x_t: torch.Tensor, t: torch.Tensor | int) -> torch.Tensor:
        B = obs.shape[0]
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            raise ValueError(f"ChunkUNet expects obs of shape (B, {self.obs_dim}), got {tuple(obs.shape)}")
        if x_t.shape != (B, self.act_dim):
            raise ValueError(f"ChunkUNet expects x_t of shape ({B}, {self.act_dim}) (a flattened chunk of "
                             f"{self.horizon} x {self.step_dim}), got {tuple(x_t.shape)}")
        t = torch.as_tensor(t)
        if t.ndim == 0:
            t = t.expand(B)
        if t.shape != (B,):
            raise ValueError(f"ChunkUNet expects t of shape ({B},) (one timestep per row), got {tuple(t.shape)}")
        cond = torch.cat([self.t_embed(t), obs], dim=-1)                    # (B, t_dim + To * O)
        x = x_t.reshape(B, self.horizon, self.step_dim).transpose(1, 2)      # (B, A, Tp): channels = action dims
        skips = []
        for first, second, down in self.down:
            x = second(first(x, cond), cond)
            skips.append(x)
            x = down(x)
        skips.pop()                                                          # the deepest level is the middle's input
        for block in self.middle:
            x = block(x, cond)
        for upsample, first, second in self.up:
            x = torch.cat([upsample(x), skips.pop()], dim=1)
            x = second(first(x, cond), cond)
        return self.head(x).transpose(1, 2).reshape(B, self.act_dim)         # (B, Tp * A)


__all__ = ["ChunkUNet", "ConvBlock", "FiLMBlock"]
