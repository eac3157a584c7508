"""The cosine schedule and DDIM: coefficients, v-prediction identities, exact recovery with a perfect model."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from ecflow_opt.errors import InvalidInputError  # noqa: E402
from ecflow_opt.learn.schedule import CosineSchedule  # noqa: E402


def test_coefficients():
    s = CosineSchedule(1000)
    torch.testing.assert_close(s.alpha**2 + s.sigma**2, torch.ones(1000))
    assert torch.all(s.alpha[1:] <= s.alpha[:-1]) and s.alpha[500] < s.alpha[100]  # noise grows with t
    assert s.alpha[0] > 0.99 and s.alpha[-1] < 0.01


def test_v_prediction_identities():
    s = CosineSchedule(100)
    g = torch.Generator().manual_seed(0)
    x, eps = torch.randn(5, 7, generator=g), torch.randn(5, 7, generator=g)
    t = torch.tensor([0, 10, 50, 90, 99])
    z = s.add_noise(x, eps, t)
    torch.testing.assert_close(s.predict_x(z, s.v_target(x, eps, t), t), x, atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("steps", [1, 3, 25])
def test_ddim_with_the_true_velocity_recovers_the_sample(steps):
    """With v from the true (x, ε) pair the deterministic DDIM chain lands on x for any number of steps."""
    s = CosineSchedule(1000)
    g = torch.Generator().manual_seed(1)
    x, eps = torch.randn(4, 3, generator=g), torch.randn(4, 3, generator=g)
    ts = s.ddim_timesteps(steps)
    assert ts[0] == 999 and ts[-1] == 0 and len(ts) == steps if steps > 1 else ts == [999]
    z = s.add_noise(x, eps, torch.full((4,), ts[0]))
    for i, t in enumerate(ts):
        v = s.v_target(x, eps, torch.full((4,), t))
        z = s.ddim_step(z, v, t, ts[i + 1] if i + 1 < len(ts) else None)
    torch.testing.assert_close(z, x, atol=1e-4, rtol=1e-4)
    with pytest.raises(InvalidInputError, match="sampling steps"):
        s.ddim_timesteps(0)
