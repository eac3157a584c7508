"""The cosine noise schedule and the DDIM sampler step, with v-prediction.

ᾱ(t) = f(t)/f(0), f(t) = cos²(π/2 · (t/S + s)/(1 + s)), s = 0.008, for t = 1..S (clipped to [1e-5, 0.9999]).
A sample is z_t = α_t x + σ_t ε with α_t = √ᾱ(t), σ_t = √(1 − ᾱ(t)); the network predicts
v = α_t ε − σ_t x, from which x̂ = α_t z_t − σ_t v̂ and ε̂ = σ_t z_t + α_t v̂. A deterministic DDIM step
(η = 0) from t to t' < t is z_t' = α_t' x̂ + σ_t' ε̂.
"""

from __future__ import annotations

import math

import torch

from ..errors import InvalidInputError


class CosineSchedule:
    def __init__(self, steps: int = 1000, offset: float = 0.008):
        self.steps = int(steps)
        t = torch.arange(1, self.steps + 1, dtype=torch.float64) / self.steps
        f = torch.cos((t + offset) / (1 + offset) * math.pi / 2) ** 2
        abar = (f / math.cos(offset / (1 + offset) * math.pi / 2) ** 2).clamp(1e-5, 0.9999)
        self.alpha = abar.sqrt().float()
        self.sigma = (1 - abar).sqrt().float()

    def to(self, device: torch.device | str) -> CosineSchedule:
        """Move the coefficient tables to ``device`` (where the model trains); returns self."""
        self.alpha, self.sigma = self.alpha.to(device), self.sigma.to(device)
        return self

    def _coef(self, t: torch.Tensor, like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        shape = (-1,) + (1,) * (like.ndim - 1)
        return self.alpha[t].view(shape), self.sigma[t].view(shape)

    def add_noise(self, x: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        a, s = self._coef(t, x)
        return a * x + s * noise

    def v_target(self, x: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        a, s = self._coef(t, x)
        return a * noise - s * x

    def predict_x(self, z: torch.Tensor, v: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        a, s = self._coef(t, z)
        return a * z - s * v

    def ddim_timesteps(self, n: int) -> list[int]:
        """``n`` timesteps from the noisiest (S−1) down, evenly spaced."""
        if int(n) != n or not 1 <= n <= self.steps:
            raise InvalidInputError(f"sampling steps must be an integer in [1, {self.steps}], got {n!r}")
        return sorted({round(x) for x in torch.linspace(self.steps - 1, 0, int(n)).tolist()}, reverse=True)

    def ddim_step(self, z: torch.Tensor, v: torch.Tensor, t: int, t_next: int | None) -> torch.Tensor:
        """One step from t to ``t_next`` (None: return the clean estimate)."""
        a, s = self.alpha[t], self.sigma[t]
        x = a * z - s * v
        if t_next is None:
            return x
        eps = s * z + a * v
        return self.alpha[t_next] * x + self.sigma[t_next] * eps
