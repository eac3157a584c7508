"""Closed-loop execution: oracle episodes succeed, stalls trigger replans, failed solves never move the arm."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("metaworld")

from ecflow_opt.errors import InvalidInputError  # noqa: E402
from ecflow_opt.sim.executor import Executor, ExecutorConfig, Plan, straight_line  # noqa: E402
from ecflow_opt.sim.oracle import OracleFlow  # noqa: E402
from ecflow_opt.sim.scene import Scene  # noqa: E402


def _episode(task: str, seed: int, **config):
    with Scene(task, seed) as scene:
        oracle = OracleFlow(scene, seed=seed)
        actions = []
        executor = Executor(scene, oracle, ExecutorConfig(**config),
                            on_step=lambda s, plan, i: actions.append(plan.grip[i]))
        result = executor.run()
        oracle.twin.close()
    return result, np.array(actions)


def test_short_oracle_episode_succeeds():
    result, _ = _episode("button-press", 5)
    assert result.success and result.status == "success"
    assert result.steps < 400 and result.plans == 1 and result.failed_solves == 0


@pytest.mark.slow
@pytest.mark.parametrize("task", ["basketball", "assembly"])
def test_avdc_grasp_carry_place_tasks_succeed_with_the_oracle(task):
    """AVDC's two tasks beyond the paper's nine: grasp, carry and place (a ball into the hoop, the ring onto
    the peg) within Meta-World's 500 steps."""
    result, grip = _episode(task, 0)
    assert result.success and result.status == "success"
    assert result.steps < 400 and result.failed_solves == 0
    assert grip[0] == -1.0 and np.any(grip == 1.0)  # open on approach, closed to carry


def test_grasp_episode_closes_the_gripper_and_succeeds():
    result, grip = _episode("hammer", 0, gripper="flow")
    assert result.success
    assert grip[0] == -1.0 and grip[-1] == 1.0  # open on approach, closed on the hammer


def test_a_measured_state_past_a_soft_limit_is_planned_from_the_limit():
    """Meta-World's joint limits are soft (measured: right_j1 past its limit in button-press-topdown); such a
    state is planned from the nearest state within the limits instead of ending the episode."""
    with Scene("button-press", 5) as scene:
        oracle = OracleFlow(scene, seed=5)

        def past_the_limit(scene):
            flow = oracle(scene)
            q0 = flow.q0.copy()
            q0[1] = scene.robot.upper[1] + 0.05
            return flow.replace(q0=q0)

        result = Executor(scene, past_the_limit, ExecutorConfig(max_steps=20)).run()
        oracle.twin.close()
    assert result.status == "step limit reached" and result.solve_status == ["solved"]


def test_failed_solves_hold_still_and_end_after_the_replans():
    with Scene("door-open", 0) as scene:
        oracle = OracleFlow(scene, n_points=3, seed=0)  # too few points: every solve reports not ok
        hand0 = scene.hand_position()
        result = Executor(scene, oracle, ExecutorConfig(max_replans=2)).run()
        assert not result.success and result.status == "out of replans"
        assert result.plans == 3 and result.failed_solves == 3
        assert all("too few points" in s for s in result.solve_status)
        assert np.linalg.norm(scene.hand_position() - hand0) < 0.01
        oracle.twin.close()


def test_stall_rule():
    ex = Executor.__new__(Executor)
    ex.config = ExecutorConfig(stall_steps=15)
    plan = straight_line(np.zeros(3), np.array([0.2, 0.0, 0.0]), 0.005, -1.0)  # 40 steps
    still = [np.zeros(3)] * 20
    assert ex._stalled(plan, 20, 20, still)  # target 10 cm ahead, hand not moving
    assert not ex._stalled(plan, 20, 10, still)  # too soon after planning
    moving = [np.array([0.005 * i, 0.0, 0.0]) for i in range(20)]
    assert not ex._stalled(plan, 20, 20, moving)
    at_target = [plan.targets[5]] * 20
    assert not ex._stalled(plan, 5, 20, at_target)  # holding where the plan says: not a stall
    assert ex._stalled(plan, len(plan), 60, [plan.targets[-1]] * 20)  # plan over, no success
    hold = Plan.hold(np.zeros(3), 1.0, 30)
    hold.watch[:] = False
    assert not ex._stalled(hold, 20, 20, still)


def test_plan_pieces():
    line = straight_line(np.zeros(3), np.array([0.0, 0.0, 0.1]), 0.006, 1.0)
    assert len(line) == 17 and np.allclose(line.targets[-1], [0, 0, 0.1])
    assert np.all(np.linalg.norm(np.diff(line.targets, axis=0), axis=1) <= 0.006 + 1e-12)
    both = line.then(Plan.hold(line.targets[-1], -1.0, 5))
    assert len(both) == 22 and both.grip[-1] == -1.0


def test_bad_config():
    with pytest.raises(InvalidInputError, match="gripper rule"):
        ExecutorConfig(gripper="magic")
    with pytest.raises(InvalidInputError, match="mode must be"):
        ExecutorConfig(mode="teleport")


def test_paper_rule_grasps_at_the_object_mask():
    """Grasp tasks under the paper's rule: the plan closes the gripper at the object's mask medoid."""
    with Scene("shelf-place", 0) as scene:
        oracle = OracleFlow(scene, seed=0)
        plan = Executor(scene, oracle, ExecutorConfig(gripper="paper")).plan()
        first_closed = int(np.argmax(plan.grip == 1.0))
        assert plan.grip[0] == -1.0 and plan.grip[first_closed] == 1.0
        tcp = plan.targets[first_closed] - scene.tcp_offset()
        block = scene.data.body("obj").xpos
        assert np.linalg.norm(tcp[:2] - block[:2]) < 0.03
        oracle.twin.close()
    with Scene("door-open", 0) as scene:  # a push task: closed all along
        oracle = OracleFlow(scene, seed=0)
        plan = Executor(scene, oracle, ExecutorConfig(gripper="paper")).plan()
        assert np.all(plan.grip == 1.0)
        oracle.twin.close()


def test_a_grasp_point_near_the_object_is_moved_onto_it():
    """The flow rule's grasp point moves onto the grasp object's top (its pixels lifted with depth) when within
    snap_grasp_m horizontally; on the hammer's long handle (lying along x) it moves across the handle onto its
    axis and keeps the flow's place along it. A point above the handle comes down until the grasp closes at
    the handle's mid height (the handle lies on the table, its top 2 cm up); a lower one keeps its height; a
    point far away is left alone."""
    with Scene("hammer", 3) as scene:
        config = ExecutorConfig(snap_grasp_m=0.08)
        executor = Executor(scene, lambda s: None, config)
        _, points = executor._object_pixels()
        handle = scene.data.body("hammer").xpos
        assert len(points) > 50 and np.percentile(np.linalg.norm(points[:, :2] - handle[:2], axis=1), 90) < 0.25
        off = points[np.argmin(np.linalg.norm(points[:, :2] - handle[:2], axis=1))] + np.array([0.0, -0.045, 0.02])
        snapped = executor._snap_to_object(off)
        assert np.min(np.linalg.norm(points[:, :2] - snapped[:2], axis=1)) < 0.01 < np.linalg.norm(snapped - off)
        assert abs(snapped[0] - off[0]) < 0.005 and abs(snapped[1] - handle[1]) < 0.006
        top = points[np.linalg.norm(points[:, :2] - snapped[:2], axis=1) < 0.015, 2].max()
        assert abs(top - 0.02) < 0.002
        assert abs(snapped[2] - config.grasp_depth_m - 0.5 * top) < 0.002  # closes at the handle's mid height
        low = off - np.array([0.0, 0.0, off[2] - 0.005])
        assert executor._snap_to_object(low)[2] == low[2]
        far = off + np.array([0.0, -0.2, 0.0])
        np.testing.assert_array_equal(executor._snap_to_object(far), far)


@pytest.mark.parametrize("seed", [0, 7])
def test_a_grasp_point_beside_or_over_the_block_moves_to_its_centre(seed):
    """Shelf-place's 4 cm block: from points up to 6 cm beside it or over its edge, the grasp point lands on
    the block's true centre (the simulator's body position) within 4 mm, although the camera sees a side face
    too (the mean of all the block's lifted points lies about 8 mm toward the camera)."""
    with Scene("shelf-place", seed) as scene:
        executor = Executor(scene, lambda s: None, ExecutorConfig(snap_grasp_m=0.08))
        centre = scene.data.body("obj").xpos
        for angle in np.linspace(0.0, 2 * np.pi, 8, endpoint=False):
            for r in (0.015, 0.06):
                start = centre + np.array([r * np.cos(angle), r * np.sin(angle), 0.03])
                snapped = executor._snap_to_object(start)
                assert np.linalg.norm(snapped[:2] - centre[:2]) < 0.004, (angle, r, snapped, centre)
                # 3 cm over the block's centre, hence 1 cm over its top: the grasp closes at the centre's height
                assert abs(snapped[2] - executor.config.grasp_depth_m - centre[2]) < 0.003, (snapped, centre)


@pytest.mark.parametrize("seed", [0, 7])
def test_without_segmentation_the_grasp_point_still_lands_on_the_block(seed):
    """Realistic perception (noisy depth, no segmentation): from points up to 6 cm beside the block, the grasp
    point lands within 2 cm of its centre, half its width, so the fingers close on it (measured: 1.5 cm at most)."""
    with Scene("shelf-place", seed, perception="realistic") as scene:
        executor = Executor(scene, lambda s: None, ExecutorConfig(snap_grasp_m=0.08))
        centre = scene.data.body("obj").xpos.copy()
        for angle in np.linspace(0.0, 2 * np.pi, 8, endpoint=False):
            for r in (0.015, 0.06):
                snapped = executor._snap_to_object(centre + np.array([r * np.cos(angle), r * np.sin(angle), 0.03]))
                assert np.linalg.norm(snapped[:2] - centre[:2]) < 0.02, (angle, r, snapped, centre)
