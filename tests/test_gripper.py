"""Gripper closure from finger flow, against the simulator's finger joints."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("metaworld")

from ecflow_opt import solve_horizon  # noqa: E402
from ecflow_opt.gripper import finger_links, finger_separation, gripper_closure  # noqa: E402
from ecflow_opt.sim.oracle import OracleFlow  # noqa: E402
from ecflow_opt.sim.scene import FINGER_PADS, Scene  # noqa: E402


def test_finger_links_and_separation_match_mujoco(sawyer):
    names = {sawyer.links[j].name for j in finger_links(sawyer)}
    assert names == set(FINGER_PADS)
    with Scene("door-open", seed=0) as scene:
        m, d = scene.model, scene.data
        adr = [m.jnt_qposadr[m.joint(j).id] for j in sawyer.gripper.joints]
        for g in ([0.0, 0.0], [0.02, -0.015], [0.04, -0.03]):
            d.qpos[adr] = g
            scene.mujoco.mj_forward(m, d)
            assert finger_separation(sawyer, np.array(g)) == pytest.approx(scene.gripper_separation(), abs=1e-6)
    assert finger_separation(sawyer) == pytest.approx(0.094, abs=1e-3)  # the reference opening: open


def test_closure_from_flow_tracks_the_hammer_grasp():
    """With the expert's true arm states, the flow of the finger points gives the true closure (median 3 mm);
    with the solved states (fingers excluded from the arm fit) it is within 12 mm where the grasp holds."""
    with Scene("hammer", seed=1) as scene:
        oracle = OracleFlow(scene, seed=1)
        before = scene.get_state()
        flow = oracle(scene)
        states = oracle.rollout(before)
        frames = np.round(np.linspace(0, len(states) - 1, flow.horizon + 1)).astype(int)
        q_true, sep = [], []
        for f in frames[1:]:
            oracle.twin.set_state(states[f])
            q_true.append(oracle.twin.joint_state()[0])
            sep.append(oracle.twin.gripper_separation())
        truth = scene.gripper_separation() - np.array(sep)
        sol = solve_horizon(flow, scene.robot, exclude_links=FINGER_PADS, link_balance=1.0)
        assert sol.ok
        exact = dataclasses.replace(sol, q=np.clip(np.array(q_true), scene.robot.lower, scene.robot.upper))
        est_true_q = gripper_closure(flow, exact, scene.robot)
        est = gripper_closure(flow, sol, scene.robot)
        oracle.twin.close()
    seen = np.isfinite(est_true_q)
    assert seen.sum() >= 6
    err = np.abs(est_true_q[seen] - truth[seen])
    assert np.median(err) < 0.003 and np.max(err) < 0.012
    assert truth.max() > 0.04  # the grasp closes the fingers by more than 4 cm
    ok = np.isfinite(est)
    assert np.median(np.abs(est[ok] - truth[ok])) < 0.012


def test_a_half_open_gripper_commanded_open_stays_open_until_the_flow_shows_it_open():
    """The Panda starts half open (4.2 cm, below the 6.4 cm that reads as closed): a frame before the flow's
    fingers open is no grasp; the closing after it is."""
    from ecflow_opt.gripper import closed_states

    closure = np.array([0.0, 0.001, -0.038, -0.038, 0.0, 0.002, 0.002])  # open to 8 cm, then close on a cube
    closed = closed_states(closure, 0.042, False, 0.064)
    np.testing.assert_array_equal(closed, [False, False, False, False, True, True, True])
    assert closed_states(closure, 0.042, True, 0.064)[1]  # commanded closed: what it reads
    np.testing.assert_array_equal(closed_states(np.array([0.0, np.nan, 0.03, 0.03]), 0.08, False, 0.064),
                                  [False, False, True, True])  # open at the start: closes when it closes
    # PickPlaceCan's can (validation seed 34): open for one frame only, which the median smooths away
    one_frame_open = np.array([0.0, -0.037, -0.008, -0.008, -0.008, 0.0, -0.036])
    np.testing.assert_array_equal(closed_states(one_frame_open, 0.042, False, 0.064),
                                  [False, True, True, True, True, True, False])


def test_the_relative_reading_closes_on_a_damped_flow_that_the_level_never_sees_open():
    """PickPlaceCan validation seed 25's first plan (the release's flow): the fingers open to 6.3 cm, close on
    the can at 4.4 cm; below the 6.4 cm level, the absolute reading never opens, so never grasps."""
    from ecflow_opt.gripper import closed_states, closed_states_relative

    sep = np.array([0.042, 0.063, 0.063, 0.044, 0.044, 0.045, 0.046, 0.054, 0.057])
    closure = 0.042 - sep
    assert not closed_states(closure, 0.042, False, 0.064).any()
    np.testing.assert_array_equal(closed_states_relative(closure, 0.042, False, 0.016),
                                  [False, False, False, True, True, True, True, True, True])


def test_the_relative_reading_opens_again_and_holds_through_unseen_frames():
    """Stack's pattern: open, close on the cube, hidden for a frame, open on the placed cube."""
    from ecflow_opt.gripper import closed_states_relative

    sep = np.array([0.042, 0.087, 0.087, 0.055, np.nan, 0.054, 0.054, 0.090, 0.088])
    closed = closed_states_relative(0.042 - sep, 0.042, False, 0.016)
    np.testing.assert_array_equal(closed, [False, False, False, True, True, True, True, False, False])
    # holding at the start: it opens only where the fingers widen by the change
    held = closed_states_relative(0.05 - np.array([0.05, 0.055, 0.06, 0.07]), 0.05, True, 0.016)
    np.testing.assert_array_equal(held, [True, True, True, False])


def test_the_gap_reading_releases_a_held_can_that_the_fixed_change_keeps():
    """PickPlaceCan validation seed 27's first plan (the release's flow): closed on the can at 4.4 cm, the flow
    rises from 4.0 to 5.1 and 5.6 at its end. A rise of 1.6 cm is never shown; 0.2 of the 4.0 cm gap left to
    the full 8 cm (0.8 cm) is, at the first frame whose median passes it."""
    from ecflow_opt.gripper import closed_states_relative

    sep = np.array([0.0417, 0.0626, 0.0666, 0.0438, 0.0427, 0.0440, 0.0401, 0.0509, 0.0560])
    fixed = closed_states_relative(0.0417 - sep, 0.0417, False, 0.016)
    gap = closed_states_relative(0.0417 - sep, 0.0417, False, 0.016, full_m=0.08)
    np.testing.assert_array_equal(fixed, [False, False, False, True, True, True, True, True, True])
    np.testing.assert_array_equal(gap, [False, False, False, True, True, True, True, False, False])
    # the gap's threshold does not touch closing, and on nothing held (narrowest 0) it is the fixed change
    shut = np.array([0.08, 0.08, 0.0, 0.0, 0.012, 0.015, 0.03])
    np.testing.assert_array_equal(closed_states_relative(0.08 - shut, 0.08, False, 0.016, full_m=0.08),
                                  closed_states_relative(0.08 - shut, 0.08, False, 0.016))


def test_a_lower_closing_threshold_keeps_the_release_share():
    """PickPlaceCan validation seed 33's first plan (the release's flow): 5.0 cm at its widest, 4.0 and 3.7 cm
    at the can (a 1.0 cm fall of the median, under the 1.6 cm of close_ratio 0.8), 8.7 and 9.5 cm over the bin.
    A 0.8 cm fall closes it at the can; with the release's share kept at 0.2 of the gap it holds the can a frame
    longer (to 4.4 cm) than the share tied to the closing (0.1) does."""
    from ecflow_opt.gripper import closed_states_relative

    sep = np.array([0.042, 0.050, 0.048, 0.040, 0.037, 0.044, 0.047, 0.087, 0.095])
    base = closed_states_relative(0.042 - sep, 0.042, False, 0.016, full_m=0.08)
    lower = closed_states_relative(0.042 - sep, 0.042, False, 0.008, full_m=0.08, release_ratio=0.2)
    tied = closed_states_relative(0.042 - sep, 0.042, False, 0.008, full_m=0.08)
    assert not base.any()
    assert lower.tolist() == [False] * 3 + [True] * 3 + [False] * 3
    assert tied.tolist() == [False] * 3 + [True] * 2 + [False] * 4


def test_fingers_holding_a_lever_open_only_past_it():
    """Door validation seed 32's first plan (the release's flow): closed on the lever, held 4.2 cm apart, the
    flow shows the fingers at 3.2, hidden, 0.3 and 3.9 cm (the hand's roll, read as the fingers'): the gap
    reading opens at the 0.3 cm frame (its median 3.2 cm), the held reading keeps the lever. PickPlaceCan seed
    27's can, held 4.4 cm apart, the flow rising to 5.1 and 5.6 cm: released once the median passes
    4.4 + 0.2 (8 − 4.4) cm."""
    from ecflow_opt.gripper import closed_states_relative, closed_while_holding

    door = np.array([0.048, 0.032, np.nan, np.nan, 0.003, 0.039])
    gap = closed_states_relative(0.048 - door, 0.048, True, 0.016, full_m=0.08)
    assert gap.tolist() == [True, True, True, True, False, False]
    assert closed_while_holding(door, 0.042, 0.2, 0.08).all()
    can = np.array([0.0438, 0.0427, 0.0440, 0.0401, 0.0509, 0.0560])
    assert closed_while_holding(can, 0.044, 0.2, 0.08).tolist() == [True] * 5 + [False]


@given(st.lists(st.floats(0.0, 0.08), min_size=2, max_size=12), st.booleans())
@settings(max_examples=100, deadline=None)
def test_the_relative_and_absolute_readings_share_what_a_fully_open_flow_shows(seps, start_closed):
    """A flow that only ever shows the fingers fully open (8 cm) or shut on nothing (0): both readings agree
    from the first frame shown open on, whatever the start."""
    from ecflow_opt.gripper import closed_states, closed_states_relative

    sep = np.where(np.asarray(seps) > 0.04, 0.08, 0.0)
    sep[0] = 0.08 if not start_closed else 0.0
    closure = sep[0] - sep
    a = closed_states(closure, sep[0], start_closed, 0.064)
    r = closed_states_relative(closure, sep[0], start_closed, 0.016)
    np.testing.assert_array_equal(a, r)


def test_an_unknown_finger_reading_is_refused():
    from ecflow_opt.errors import InvalidInputError
    from ecflow_opt.sim.joint_executor import JointExecutorConfig

    with pytest.raises(InvalidInputError, match="finger_reading"):
        JointExecutorConfig(finger_reading="level")


def test_the_own_frame_keeps_a_widest_frame_open_that_its_median_closes():
    """Door validation seed 41's second plan (the release's flow): 8.0, 11.4, 9.8, 6.9 cm. Frame 1's median
    (9.8) lies 1.6 cm under the 11.4 it shows itself, so the median alone closes there; with the frame's own
    separation required past the change too, frame 2 (9.8 cm, median 9.8) is the first to close."""
    from ecflow_opt.gripper import closed_states_relative

    sep = np.array([0.080, 0.114, 0.098, 0.069, 0.056, np.nan, np.nan, 0.082, 0.050])
    median = closed_states_relative(0.08 - sep, 0.08, False, 0.008, full_m=0.08)
    own = closed_states_relative(0.08 - sep, 0.08, False, 0.008, full_m=0.08, own_frame=True)
    assert median[1] and not own[1]
    assert own[2]
    np.testing.assert_array_equal(own[2:], median[2:])
    # clipped to the full opening (the executor's clip_opening), the closing waits for the fall below 8 cm
    clipped = closed_states_relative(0.08 - np.minimum(sep, 0.08), 0.08, False, 0.008, full_m=0.08, own_frame=True)
    np.testing.assert_array_equal(clipped[:4], [False, False, False, True])


def test_the_own_frame_changes_nothing_where_frame_and_median_agree():
    """Stack's pattern (a clean open, close, open): the own-frame reading is the median's."""
    from ecflow_opt.gripper import closed_states_relative

    sep = np.array([0.042, 0.087, 0.087, 0.055, np.nan, 0.054, 0.054, 0.090, 0.088])
    for full in (None, 0.08):
        np.testing.assert_array_equal(closed_states_relative(0.042 - sep, 0.042, False, 0.016, full),
                                      closed_states_relative(0.042 - sep, 0.042, False, 0.016, full, own_frame=True))
