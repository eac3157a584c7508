"""The network: the parametrisation of tracks, zero-initialised outputs, and the goal branch's gradient
reaching the flow branch (the co-training of the paper)."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from conftest import tiny_config  # noqa: E402

from ecflow_opt.learn.model import FlowModel  # noqa: E402
from ecflow_opt.learn.schedule import CosineSchedule  # noqa: E402


@pytest.fixture
def batch():
    g = torch.Generator().manual_seed(0)
    tracks = torch.rand(3, 10, 5, 3, generator=g) * 2 - 1
    tracks[..., 2] = (tracks[..., 2] > 0).float()
    return {"image": torch.rand(3, 3, 48, 64, generator=g) * 2 - 1, "text": torch.randn(3, 64, generator=g),
            "tracks": tracks, "goal": torch.rand(3, 3, 48, 64, generator=g) * 2 - 1}


def test_track_parametrisation_round_trips(batch):
    model = FlowModel(tiny_config().model, 64, flow_scale=0.2)
    start, x = model.flow_target(batch["tracks"])
    assert x.shape == (3, 10, 4, 3)
    back = model.tracks_from(start, x)
    torch.testing.assert_close(back[:, :, 1:], batch["tracks"][:, :, 1:])
    torch.testing.assert_close(back[:, :, 0, :2], batch["tracks"][:, :, 0, :2])


def test_outputs_start_at_zero_and_samples_keep_the_start(batch):
    torch.manual_seed(0)
    model = FlowModel(tiny_config().model, 64)
    cond = model.condition(batch["image"], batch["text"])
    start, x = model.flow_target(batch["tracks"])
    v, hidden = model.flow(x, start, torch.tensor([5, 50, 99]), cond)
    assert torch.count_nonzero(v) == 0 and hidden.shape == (3, 10, 48)  # adaLN-zero heads
    tracks, goal = model.sample(batch["image"], batch["text"], start, CosineSchedule(100), 4,
                                torch.Generator().manual_seed(0), with_goal=True)
    torch.testing.assert_close(tracks[:, :, 0, :2], start)
    assert goal.shape == (3, 3, 24, 32)


def test_the_image_loss_trains_the_flow_branch(batch):
    torch.manual_seed(0)
    model = FlowModel(tiny_config().model, 64)
    for p in model.parameters():  # leave the zero initialisation, so gradients can flow everywhere
        p.data.add_(torch.randn_like(p) * 0.02)
    out = model.losses(**batch, schedule=CosineSchedule(100), generator=torch.Generator().manual_seed(0),
                       goal_weight=0.4)
    torch.testing.assert_close(out["loss"], out["flow"] + 0.4 * out["image"])
    out["image"].backward()
    grads = [p.grad for p in model.blocks.parameters() if p.grad is not None]
    assert grads and max(float(g.abs().max()) for g in grads) > 0
    off = FlowModel(tiny_config(goal_branch=False).model, 64)
    assert "image" not in off.losses(**batch, schedule=CosineSchedule(100), generator=torch.Generator(),
                                     goal_weight=0.4)
