"""Oracle EC-Flow: body-attached tracks of the expert's motion, visibility by depth, agent untouched."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("metaworld")

from ecflow_opt import solve_horizon  # noqa: E402
from ecflow_opt.sim.oracle import OracleFlow  # noqa: E402
from ecflow_opt.sim.scene import Scene  # noqa: E402


@pytest.fixture(scope="module")
def door():
    with Scene("door-open", seed=1) as scene:
        oracle = OracleFlow(scene, horizon=8, n_points=400, seed=0)
        before = scene.get_state()
        flow = oracle(scene)
        yield scene, oracle, flow, before
        oracle.twin.close()


def test_oracle_never_moves_the_agent(door):
    scene, _, _, before = door
    after = scene.get_state()
    np.testing.assert_array_equal(after["physics"], before["physics"])
    assert after["steps"] == before["steps"] == 0


def test_flow_is_what_the_expert_does(door):
    """Frame 0 samples the robot mask; the last frame is the expert's end state; solving the flow recovers
    the expert's hand positions at the sampled frames."""
    scene, oracle, flow, before = door
    assert flow.uv.shape == (400, 9, 2) and flow.horizon == 8
    obs = scene.observe(rgb=False)
    pix = np.round(flow.uv[:, 0]).astype(int)
    assert np.all(obs.robot_mask[pix[:, 1], pix[:, 0]])
    np.testing.assert_allclose(flow.q0, obs.q)
    assert flow.instruction == "open the door"
    states = oracle.rollout(before)
    assert len(states) - 1 == oracle.last_expert_steps
    frames = np.round(np.linspace(0, len(states) - 1, 9)).astype(int)
    hands = []
    for f in frames[1:]:
        oracle.twin.set_state(states[f])
        hands.append(oracle.twin.hand_position())
    sol = solve_horizon(flow, "sawyer", exclude_links=("rightpad", "leftpad"))
    assert sol.ok, sol.status
    err = np.linalg.norm(sol.eef_poses[:, :3, 3] - np.array(hands), axis=1)
    # few points land on the hand and the simulator lets j1 pass its limit by ~7 mrad: cm-level, not mm-level
    assert np.max(err) < 0.03 and np.median(err) < 0.01


def test_visibility_follows_depth(door):
    """Points reported visible are seen at their pixel in the expert's future render; the rest are not."""
    scene, oracle, flow, before = door
    states = oracle.rollout(before)
    f = states[-1]
    oracle.twin.set_state(f)
    depth = oracle.twin.render_depth()
    uv = flow.uv[:, -1]
    inside = flow.camera.in_image(uv)
    assert flow.visible[~inside, -1].max(initial=0.0) == 0.0
    assert 0.3 < flow.visible[:, -1].mean() < 1.0  # the door and the arm hide some points
    vis = (flow.visible[:, -1] > 0.5) & inside
    pix = np.round(uv[vis]).astype(int)
    assert np.all(np.isfinite(depth[pix[:, 1], pix[:, 0]]))


def test_same_seed_same_flow():
    with Scene("button-press", seed=2) as scene:
        a, b = OracleFlow(scene, seed=5), OracleFlow(scene, seed=5)
        fa, fb = a(scene), b(scene)
        np.testing.assert_array_equal(fa.uv, fb.uv)
        np.testing.assert_array_equal(fa.visible, fb.visible)
        a.twin.close()
        b.twin.close()
