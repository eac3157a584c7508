"""The EC-Flow prediction network: a diffusion transformer over point tokens, with a goal-image branch.

Flow branch (the paper's branch a). Each of the N tokens is one point. What is diffused is the point's
future: x = [(ũ_k − ũ_0)/s, (ṽ_k − ṽ_0)/s, 2 vis_k − 1] for frames k = 1..T, s the dataset's displacement scale;
the start (ũ_0, ṽ_0) is given, never noised. A token is the embedding of its noisy future z_t, of Fourier
features of its start, and of the image feature under its start (bilinear, from the encoder's 1/4-scale map).
Blocks: adaptive-LayerNorm-zero self-attention over points, cross-attention to the image tokens (1/16-scale
map) and the instruction token, and an MLP; the timestep, instruction and pooled image modulate every
block. The head predicts v (see :mod:`ecflow_opt.learn.schedule`).

Goal branch (branch b). The goal frame, as patches, is diffused at the same timestep t with the same design;
its conditioning adds the flow branch's output at t (its final token states, pooled into the modulation and
attended to), so L_image also trains the flow branch. Loss: L = L_flow + λ L_image.

The image encoder is a small convolutional network trained from scratch (4 stride-2 stages).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from ..errors import InvalidInputError
from .config import ModelConfig
from .schedule import CosineSchedule

FOURIER_BANDS = 8


def timestep_embedding(t: torch.Tensor, dim: int) -> torch.Tensor:
    half = dim // 2
    freqs = torch.exp(-math.log(10000.0) * torch.arange(half, dtype=torch.float32) / half)
    args = t.float()[:, None] * freqs[None]
    return torch.cat([torch.cos(args), torch.sin(args)], dim=-1)


def fourier_features(uv: torch.Tensor) -> torch.Tensor:
    """(..., 2) in [-1, 1] to (..., 2 + 4 B): the coordinates and sin/cos at frequencies 2^k π."""
    freqs = (2.0 ** torch.arange(FOURIER_BANDS, dtype=uv.dtype)) * math.pi
    args = uv[..., None] * freqs
    return torch.cat([uv, torch.sin(args).flatten(-2), torch.cos(args).flatten(-2)], dim=-1)


def modulate(x: torch.Tensor, shift: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    return x * (1 + scale) + shift


class Block(nn.Module):
    """adaLN-zero self-attention, cross-attention to a context, MLP."""

    def __init__(self, dim: int, heads: int, mlp_ratio: float):
        super().__init__()
        self.norm1 = nn.LayerNorm(dim, elementwise_affine=False, eps=1e-6)
        self.attn = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.norm_q = nn.LayerNorm(dim)
        self.norm_kv = nn.LayerNorm(dim)
        self.cross = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.norm2 = nn.LayerNorm(dim, elementwise_affine=False, eps=1e-6)
        hidden = int(dim * mlp_ratio)
        self.mlp = nn.Sequential(nn.Linear(dim, hidden), nn.GELU(approximate="tanh"), nn.Linear(hidden, dim))
        self.ada = nn.Sequential(nn.SiLU(), nn.Linear(dim, 6 * dim))
        nn.init.zeros_(self.ada[1].weight)
        nn.init.zeros_(self.ada[1].bias)

    def forward(self, x: torch.Tensor, c: torch.Tensor, ctx: torch.Tensor) -> torch.Tensor:
        s1, b1, g1, s2, b2, g2 = self.ada(c).unsqueeze(1).chunk(6, dim=-1)
        h = modulate(self.norm1(x), b1, s1)
        x = x + g1 * self.attn(h, h, h, need_weights=False)[0]
        kv = self.norm_kv(ctx)
        x = x + self.cross(self.norm_q(x), kv, kv, need_weights=False)[0]
        h = modulate(self.norm2(x), b2, s2)
        return x + g2 * self.mlp(h)


class Head(nn.Module):
    """Final adaptive LayerNorm and a zero-initialised linear output."""

    def __init__(self, dim: int, out: int):
        super().__init__()
        self.norm = nn.LayerNorm(dim, elementwise_affine=False, eps=1e-6)
        self.ada = nn.Sequential(nn.SiLU(), nn.Linear(dim, 2 * dim))
        self.out = nn.Linear(dim, out)
        for layer in (self.ada[1], self.out):
            nn.init.zeros_(layer.weight)
            nn.init.zeros_(layer.bias)

    def forward(self, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        shift, scale = self.ada(c).unsqueeze(1).chunk(2, dim=-1)
        return self.out(modulate(self.norm(x), shift, scale))


def _stage(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride=2, padding=1), nn.GroupNorm(8, cout), nn.SiLU(),
                         nn.Conv2d(cout, cout, 3, padding=1), nn.GroupNorm(8, cout), nn.SiLU())


class ImageEncoder(nn.Module):
    """(B, 3, H, W) in [-1, 1] to a 1/4-scale map (B, 64, H/4, W/4) and a 1/16-scale map (B, dim, H/16, W/16)."""

    def __init__(self, dim: int):
        super().__init__()
        self.fine = nn.Sequential(_stage(3, 32), _stage(32, 64))
        self.coarse = nn.Sequential(_stage(64, 96), _stage(96, dim))

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        fine = self.fine(image)
        return fine, self.coarse(fine)


class Conditioning:
    """What both branches are conditioned on, computed once per image and instruction."""

    def __init__(self, fine: torch.Tensor, tokens: torch.Tensor, vector: torch.Tensor):
        self.fine, self.tokens, self.vector = fine, tokens, vector


class FlowModel(nn.Module):
    """Both branches and the shared encoders (see the module docstring).

    Args:
        config: the model shape.
        text_dim: size of the instruction embedding.
        flow_scale: s, the displacement scale of normalised coordinates (set from the training data).
    """

    def __init__(self, config: ModelConfig, text_dim: int, flow_scale: float = 0.1):
        super().__init__()
        self.config = config
        D, T = config.width, config.horizon
        w, h = config.image_size
        if w % 16 or h % 16:
            raise InvalidInputError(f"image_size {config.image_size} must be multiples of 16")
        self.register_buffer("flow_scale", torch.tensor(float(flow_scale)))
        self.encoder = ImageEncoder(D)
        self.image_pos = nn.Parameter(torch.zeros(1, (w // 16) * (h // 16), D))
        self.text_proj = nn.Linear(text_dim, D)
        self.pool_proj = nn.Linear(D, D)
        self.time_mlp = nn.Sequential(nn.Linear(D, D), nn.SiLU(), nn.Linear(D, D))
        self.z_in = nn.Linear(3 * T, D)
        self.start_in = nn.Linear(2 + 4 * FOURIER_BANDS, D)
        self.local_in = nn.Linear(64, D)
        self.blocks = nn.ModuleList(Block(D, config.heads, config.mlp_ratio) for _ in range(config.depth))
        self.head = Head(D, 3 * T)
        nn.init.normal_(self.image_pos, std=0.02)
        if config.goal_branch:
            self.goal = GoalBranch(config)

    # ------------------------------------------------------------------------------------------ parts
    def condition(self, image: torch.Tensor, text: torch.Tensor) -> Conditioning:
        fine, coarse = self.encoder(image)
        tokens = coarse.flatten(2).transpose(1, 2) + self.image_pos
        text_token = self.text_proj(text)
        vector = text_token + self.pool_proj(tokens.mean(dim=1))
        return Conditioning(fine, torch.cat([tokens, text_token[:, None]], dim=1), vector)

    def time(self, t: torch.Tensor) -> torch.Tensor:
        return self.time_mlp(timestep_embedding(t, self.config.width))

    def flow(self, z: torch.Tensor, start: torch.Tensor, t: torch.Tensor, cond: Conditioning
             ) -> tuple[torch.Tensor, torch.Tensor]:
        """v̂ (B, N, T, 3) for noisy futures z (B, N, T, 3) of points starting at ``start`` (B, N, 2), and the
        final token states (B, N, D)."""
        B, N, T, _ = z.shape
        local = F.grid_sample(cond.fine, start[:, :, None, :], mode="bilinear", align_corners=False)  # (B, 64, N, 1)
        x = self.z_in(z.reshape(B, N, 3 * T)) + self.start_in(fourier_features(start)) \
            + self.local_in(local[..., 0].transpose(1, 2))
        c = cond.vector + self.time(t)
        for block in self.blocks:
            x = block(x, c, cond.tokens)
        return self.head(x, c).reshape(B, N, T, 3), x

    # ------------------------------------------------------------------------------------------ data
    def flow_target(self, tracks: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Normalised tracks (B, N, T+1, 3) to (start (B, N, 2), x (B, N, T, 3))."""
        start = tracks[:, :, 0, :2]
        disp = (tracks[:, :, 1:, :2] - start[:, :, None]) / self.flow_scale
        return start, torch.cat([disp, 2.0 * tracks[:, :, 1:, 2:] - 1.0], dim=-1)

    def tracks_from(self, start: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        """Inverse of :meth:`flow_target`: (B, N, T+1, 3) normalised tracks (visibility clipped to [0, 1])."""
        uv = start[:, :, None] + x[..., :2] * self.flow_scale
        vis = ((x[..., 2:] + 1.0) / 2.0).clamp(0.0, 1.0)
        first = torch.cat([start, torch.ones_like(start[..., :1])], dim=-1)[:, :, None]
        return torch.cat([first, torch.cat([uv, vis], dim=-1)], dim=2)

    # ------------------------------------------------------------------------------------------ training
    def losses(self, image: torch.Tensor, text: torch.Tensor, tracks: torch.Tensor, goal: torch.Tensor,
               schedule: CosineSchedule, generator: torch.Generator, goal_weight: float,
               rows: tuple[int, int] | None = None) -> dict[str, torch.Tensor]:
        """L_flow, L_image and L = L_flow + λ L_image at one timestep per sample, shared by both branches.

        ``rows`` = (first, total): the batch is rows first..first+B of a global batch of ``total`` split over
        processes; the timesteps and noise of the whole global batch are drawn from ``generator`` (on the CPU)
        and this batch's rows kept, so a split run draws what one process would."""
        B = image.shape[0]
        first, total = (0, B) if rows is None else rows
        mine = slice(first, first + B)

        def draw(shape: tuple[int, ...]) -> torch.Tensor:
            return torch.randn((total, *shape[1:]), generator=generator)[mine].to(image.device)

        cond = self.condition(image, text)
        start, x = self.flow_target(tracks)
        t = torch.randint(0, schedule.steps, (total,), generator=generator)[mine].to(image.device)
        noise = draw(x.shape)
        v, hidden = self.flow(schedule.add_noise(x, noise, t), start, t, cond)
        out = {"flow": F.mse_loss(v, schedule.v_target(x, noise, t))}
        if self.config.goal_branch:
            g = F.interpolate(goal, size=self.config.goal_size[::-1], mode="area")
            g_noise = draw(g.shape)
            g_v = self.goal(schedule.add_noise(g, g_noise, t), t, cond, hidden, self.time(t))
            out["image"] = F.mse_loss(g_v, schedule.v_target(g, g_noise, t))
            out["loss"] = out["flow"] + goal_weight * out["image"]
        else:
            out["loss"] = out["flow"]
        return out

    # ------------------------------------------------------------------------------------------ sampling
    @torch.no_grad()
    def sample(self, image: torch.Tensor, text: torch.Tensor, start: torch.Tensor, schedule: CosineSchedule,
               steps: int, generator: torch.Generator, with_goal: bool = False
               ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """DDIM (η = 0) with ``steps`` steps: normalised tracks (B, N, T+1, 3), and the goal image (B, 3, h, w)
        in [-1, 1] when ``with_goal`` (both chains run at the same timesteps)."""
        B, N = start.shape[:2]
        cond = self.condition(image, text)
        z = torch.randn((B, N, self.config.horizon, 3), generator=generator)
        with_goal = with_goal and self.config.goal_branch
        gw, gh = self.config.goal_size
        g = torch.randn((B, 3, gh, gw), generator=generator) if with_goal else None
        ts = schedule.ddim_timesteps(steps)
        for i, t in enumerate(ts):
            t_next = ts[i + 1] if i + 1 < len(ts) else None
            tt = torch.full((B,), t, dtype=torch.long)
            v, hidden = self.flow(z, start, tt, cond)
            if with_goal:
                g = schedule.ddim_step(g, self.goal(g, tt, cond, hidden, self.time(tt)), t, t_next)
            z = schedule.ddim_step(z, v, t, t_next)
        return self.tracks_from(start, z), (g.clamp(-1, 1) if with_goal else None)


class GoalBranch(nn.Module):
    """Pixel-space diffusion of the goal frame as patches, conditioned on the flow branch at the same t."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        D, Dg, p = config.width, config.goal_width, config.goal_patch
        gw, gh = config.goal_size
        self.p, self.grid = p, (gh // p, gw // p)
        self.patch_in = nn.Linear(3 * p * p, Dg)
        self.pos = nn.Parameter(torch.zeros(1, self.grid[0] * self.grid[1], Dg))
        nn.init.normal_(self.pos, std=0.02)
        self.cond_in = nn.Linear(D, Dg)
        self.flow_pool = nn.Linear(D, Dg)
        self.ctx_in = nn.Linear(D, Dg)
        self.blocks = nn.ModuleList(Block(Dg, config.heads, config.mlp_ratio) for _ in range(config.goal_depth))
        self.head = Head(Dg, 3 * p * p)

    def forward(self, g: torch.Tensor, t: torch.Tensor, cond: Conditioning, flow_hidden: torch.Tensor,
                t_emb: torch.Tensor) -> torch.Tensor:
        B, p = g.shape[0], self.p
        gh, gw = self.grid
        patches = g.reshape(B, 3, gh, p, gw, p).permute(0, 2, 4, 1, 3, 5).reshape(B, gh * gw, 3 * p * p)
        x = self.patch_in(patches) + self.pos
        c = self.cond_in(cond.vector + t_emb) + self.flow_pool(flow_hidden.mean(dim=1))
        ctx = self.ctx_in(torch.cat([cond.tokens, flow_hidden], dim=1))
        for block in self.blocks:
            x = block(x, c, ctx)
        out = self.head(x, c).reshape(B, gh, gw, 3, p, p).permute(0, 3, 1, 4, 2, 5)
        return out.reshape(B, 3, gh * p, gw * p)
