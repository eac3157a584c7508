"""Joint-level execution: jerk-limited commands, limit checks that refuse, computed-torque tracking."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ecflow_opt.errors import InvalidInputError
from ecflow_opt.sim.joint_control import jerk_limited, limit_violations
from ecflow_opt.timing import time_parameterize

DT = 1e-3


def _path(robot, rng, k=4):
    q = [rng.uniform(robot.lower * 0.5 + robot.upper * 0.5 - 0.3, robot.lower * 0.5 + robot.upper * 0.5 + 0.3)]
    for _ in range(k - 1):
        q.append(np.clip(q[-1] + rng.uniform(-0.5, 0.5, robot.n_dof), robot.lower + 0.05, robot.upper - 0.05))
    return np.stack(q)


def test_jerk_limited_commands_keep_every_limit(franka, rng):
    """TOPP-RA at the full limits steps its acceleration; the averaged commands keep position, velocity and
    acceleration limits, add the jerk limit (from rest), run from the path's start to its end, at rest, and q̇
    is q's slope."""
    for _ in range(3):
        waypoints = _path(franka, rng)
        traj = time_parameterize(waypoints, franka)
        t, q_raw, v_raw, a_raw = traj.resample(DT)
        assert np.max(np.abs(np.diff(a_raw, axis=0)) / DT / franka.jerk_limit) > 1.0  # the raw plan breaks it
        q, v, a = jerk_limited(traj, franka, DT)
        a_prev = np.vstack([np.zeros((1, franka.n_dof)), a[:-1]])
        for k in range(len(q)):
            assert not limit_violations(franka, q[k], v[k], a[k], a_prev[k], DT), k
        assert np.allclose(q[0], waypoints[0], atol=1e-3) and np.allclose(q[-1], waypoints[-1], atol=1e-9)
        assert np.allclose(v[-1], 0.0) and np.allclose(a[-1], 0.0)  # the first command leaves rest, the last is rest
        assert np.allclose(np.diff(q, axis=0) / DT, 0.5 * (v[1:] + v[:-1]), atol=0.05 * franka.velocity_limit.max())


def test_a_plan_is_cut_before_a_joint_step_no_demo_could_make(franka):
    """``feasible_frames``: with frames at most 1.04 s apart, a 4.3 rad step of joint 7 (a flipped wrist,
    beyond its 2.61 rad/s times 1.04 s) at frame 6 leaves frames 1-5; at frame 1, none; steps within every
    joint's velocity limit times the interval, or no interval, leave the plan whole (None)."""
    from ecflow_opt.sim.joint_executor import feasible_frames

    rng = np.random.default_rng(0)
    steps = rng.uniform(-0.3, 0.3, (8, 7))
    plan = lambda s: np.cumsum(np.vstack([np.zeros(7), s]), axis=0)  # noqa: E731
    assert feasible_frames(plan(steps), franka, 1.04) is None and feasible_frames(plan(steps), franka, None) is None
    flipped = steps.copy()
    flipped[5, 6] = -4.3
    assert feasible_frames(plan(flipped), franka, 1.04) == 5
    assert feasible_frames(plan(flipped), franka, 2.0) is None  # 4.3 rad within 2.61 rad/s for 2 s
    flipped[0, 0] = 0.99 * franka.velocity_limit[0] * 1.04  # just within: frame 1 kept
    assert feasible_frames(plan(flipped), franka, 1.04) == 5
    flipped[0, 0] = 1.01 * franka.velocity_limit[0] * 1.04
    assert feasible_frames(plan(flipped), franka, 1.04) == 0


def test_limit_violations_name_each_limit(franka):
    n, z = franka.n_dof, np.zeros(franka.n_dof)
    q = 0.5 * (franka.lower + franka.upper)
    assert limit_violations(franka, q, z, z, z, DT) == []
    outside = q.copy()
    outside[3] = franka.upper[3] + 0.01
    assert limit_violations(franka, outside, z, z, z, DT) == ["position"]
    fast = np.zeros(n)
    fast[0] = 1.01 * franka.velocity_limit[0]
    assert limit_violations(franka, q, fast, z, z, DT) == ["velocity"]
    hard = np.zeros(n)
    hard[6] = 1.01 * franka.acceleration_limit[6]
    assert "acceleration" in limit_violations(franka, q, z, hard, hard, DT)
    step = np.zeros(n)
    step[2] = 1.01 * franka.jerk_limit[2] * DT
    assert limit_violations(franka, q, z, step, z, DT) == ["jerk"]


@pytest.mark.parametrize("joint", range(7))
def test_a_stop_braking_towards_a_limit_keeps_it(franka, joint):
    """Joint ``joint`` moves at 30 % of its speed towards its upper limit, 3 cm short of it, while another
    joint moves near full speed (long to brake): the stop keeps every limit and ends at rest. Synchronised to
    the slow brake, the first joint's stop would run past the limit (the cascade in docs/robosuite.md)."""
    from ecflow_opt.sim.joint_control import _stop_move

    q = 0.5 * (franka.lower + franka.upper)
    v, a = np.zeros(franka.n_dof), np.zeros(franka.n_dof)
    other = (joint + 1) % franka.n_dof
    v[other] = -0.9 * franka.velocity_limit[other]
    v[joint] = 0.3 * franka.velocity_limit[joint]
    q[joint] = franka.upper[joint] - 0.03
    states = _stop_move(franka, DT, q, v, a)
    a_prev = a
    for k, state in enumerate(states):
        assert not limit_violations(franka, *state, a_prev, DT), k
        a_prev = state[2]
    assert np.allclose(states[-1][1], 0.0) and np.allclose(states[-1][2], 0.0)


@pytest.fixture(scope="module")
def lift():
    pytest.importorskip("robosuite")
    from ecflow_opt.sim.robosuite_scene import RobosuiteScene

    with RobosuiteScene("Lift", seed=1) as scene:
        yield scene


def test_computed_torque_tracks_a_plan_within_the_limits(lift):
    """A TOPP-RA plan (30 % of the limits) run by computed torque at 1 kHz: RMS joint error ≤ 0.005 rad, max
    ≤ 0.02 rad, no refused command, and the executed joint states inside every position and velocity limit."""
    from ecflow_opt.sim.joint_control import JointController

    robot = lift.robot
    q0 = lift.joint_state()[0]
    goal = np.clip(q0 + np.array([0.4, 0.3, -0.3, 0.4, 0.3, -0.3, 0.5]), robot.lower + 0.05, robot.upper - 0.05)
    traj = time_parameterize(np.stack([q0, 0.5 * (q0 + goal) + 0.1, goal]), robot, 0.3, 0.3)
    control = JointController(lift, keep_states=True)
    assert control.follow(traj, 0.08)
    control.hold(100, 0.08)
    assert control.tracking.refused_commands == 0 and control.tracking.state_violations == 0
    assert np.max(control.tracking.rms_rad()) <= 0.005 and np.max(control.tracking.max_rad()) <= 0.02
    states = np.asarray(control.tracking.states)
    assert len(states) == control.tracking.ticks >= traj.duration / DT
    assert np.all(states[:, 0] >= robot.lower) and np.all(states[:, 0] <= robot.upper)
    assert np.all(np.abs(states[:, 1]) <= robot.velocity_limit)
    assert np.abs(lift.joint_state()[0] - goal).max() < 0.005


def test_a_plan_beyond_the_limits_is_refused_and_the_arm_stops(lift):
    """A plan timed for an arm three times as fast: its first command beyond a limit is refused (not
    clipped), the plan is abandoned, and the arm comes to rest within its limits."""
    from ecflow_opt.sim.joint_control import JointController

    robot = lift.robot
    fast = dataclasses.replace(robot, velocity_limit=3 * robot.velocity_limit,
                               acceleration_limit=3 * robot.acceleration_limit, jerk_limit=3 * robot.jerk_limit)
    q0 = lift.joint_state()[0]
    goal = np.clip(q0 - np.array([0.6, 0.4, 0.3, 0.4, 0.3, 0.3, 0.5]), robot.lower + 0.05, robot.upper - 0.05)
    control = JointController(lift)
    assert not control.follow(time_parameterize(np.stack([q0, goal]), fast), 0.08)
    assert control.tracking.refused_commands == 1 and control.tracking.refusals[0] in ("velocity", "jerk",
                                                                                       "acceleration")
    assert np.allclose(control.v_c, 0.0, atol=1e-6)
    q, _, _ = lift.joint_state()
    assert np.all(q >= robot.lower) and np.all(q <= robot.upper)


def test_a_plan_into_the_table_trips_the_reflex_and_the_arm_yields(lift):
    """The hand driven 15 cm below the table top: the tracking error passes the reflex threshold, the plan
    stops (not refused: no limit was broken) and the command comes to rest where the arm is; the stop, begun
    from where the arm is, keeps the error under the tracking bound (braking from the command: 0.054 rad)."""
    from ecflow_opt.ik import solve_ik
    from ecflow_opt.kinematics import frame_poses
    from ecflow_opt.sim.joint_control import REFLEX_ERROR_RAD, TRACKING_BOUND_RAD, JointController
    from ecflow_opt.sim.robosuite_experts import TCP_FRAME

    robot = lift.robot
    state = lift.get_state()
    q0 = lift.joint_state()[0]
    T = frame_poses(robot, q0, [TCP_FRAME])[0]
    table_z = lift.data.body("cube_main").xpos[2] - 0.02  # the cube's bottom rests on the table
    T[2, 3] = table_z - 0.15
    goal, _ = solve_ik(robot, T, q0, TCP_FRAME, max_iter=300)
    control = JointController(lift)
    try:
        assert not control.follow(time_parameterize(np.stack([q0, goal]), robot, 0.3, 0.3), 0.08)
        assert control.tracking.reflexes == 1 and control.tracking.refused_commands == 0
        assert np.allclose(control.v_c, 0.0, atol=1e-6)
        assert np.abs(control.q_c - lift.joint_state()[0]).max() < REFLEX_ERROR_RAD  # rested where the arm is
        assert max(control.tracking.max_rad()) < TRACKING_BOUND_RAD
        print("MAXERR", max(control.tracking.max_rad()))
        assert frame_poses(robot, lift.joint_state()[0], [TCP_FRAME])[0][2, 3] > table_z - 0.03
    finally:
        lift.set_state(state)


def test_a_hold_after_a_stop_cut_short_brings_the_command_to_rest_first(lift):
    """The last command still moving (as when a stop's command was refused): the hold first stops it
    jerk-limited, then holds, and refuses nothing (a step to rest would break the jerk limit every tick)."""
    from ecflow_opt.sim.joint_control import JointController

    state = lift.get_state()
    control = JointController(lift)
    try:
        control.v_c = 0.2 * lift.robot.velocity_limit * np.array([1, -1, 1, -1, 1, -1, 1])
        control.a_c = 0.5 * lift.robot.acceleration_limit * np.array([-1, 1, -1, 1, -1, 1, -1])
        control.hold(100, 0.08)
        assert control.tracking.refused_commands == 0 and control.tracking.ticks > 100
        assert np.allclose(control.v_c, 0.0) and np.allclose(control.a_c, 0.0)
    finally:
        lift.set_state(state)


@pytest.mark.slow
def test_an_oracle_lift_episode_succeeds_at_the_joint_level():
    """The oracle's flow of the scripted Lift expert, solved for the Panda, timed by TOPP-RA and run by
    computed torque at 1 kHz with a grasp phase, lifts the cube (seed 3), within the tracking bound."""
    pytest.importorskip("robosuite")
    from ecflow_opt.sim.joint_executor import JointExecutor
    from ecflow_opt.sim.oracle import OracleFlow
    from ecflow_opt.sim.robosuite_scene import RobosuiteScene

    with RobosuiteScene("Lift", seed=3) as scene:
        record = JointExecutor(scene, OracleFlow(scene, seed=3)).run()
    assert record["success"] and record["refused_commands"] == 0, record["status"]
    assert max(record["tracking_rms_rad"]) <= 0.005 and max(record["tracking_max_rad"]) <= 0.02


@pytest.mark.slow
def test_after_a_grasp_the_plan_that_led_to_it_goes_on():
    """With ``after_grasp="follow"`` the first plan's own frames after the grasp lift the cube: the oracle's
    Lift episode succeeds in one plan, where replanning after the grasp takes two."""
    pytest.importorskip("robosuite")
    from ecflow_opt.sim.joint_executor import JointExecutor, JointExecutorConfig
    from ecflow_opt.sim.oracle import OracleFlow
    from ecflow_opt.sim.robosuite_scene import RobosuiteScene

    plans = {}
    for after in ("follow", "replan"):
        with RobosuiteScene("Lift", seed=3) as scene:
            record = JointExecutor(scene, OracleFlow(scene, seed=3), JointExecutorConfig(after_grasp=after)).run()
        assert record["success"] and record["refused_commands"] == 0, (after, record["status"])
        plans[after] = record["plans"]
    assert plans == {"follow": 1, "replan": 2}
    with pytest.raises(InvalidInputError, match="after_grasp"):
        JointExecutorConfig(after_grasp="wait")


def test_a_measured_state_outside_the_limits_is_caught(franka):
    from ecflow_opt.sim.joint_control import _outside_limits

    mid, zero = 0.5 * (franka.lower + franka.upper), np.zeros(franka.n_dof)
    assert not _outside_limits(franka, mid, zero)
    past = mid.copy()
    past[1] = franka.upper[1] + 0.01
    assert _outside_limits(franka, past, zero)
    fast = zero.copy()
    fast[3] = 1.01 * franka.velocity_limit[3]
    assert _outside_limits(franka, mid, fast)


def test_a_plan_onto_a_limit_keeps_a_margin_inside_it(lift):
    """A follow whose waypoint lies 1 cm past joint 7's lower limit (a solve's bound, a flow pulling past it) ends
    ``LIMIT_MARGIN_RAD`` inside the limit, not on it, and no measured state leaves the limits."""
    from ecflow_opt.sim.joint_executor import LIMIT_MARGIN_RAD, JointExecutor

    executor = JointExecutor(lift, lambda scene: None)
    robot, c = executor.robot, executor.controller
    q0 = c.q_c.copy()
    past = q0.copy()
    past[6] = robot.lower[6] - 0.01
    assert executor._follow(np.stack([q0, past]), np.zeros(2, dtype=bool))
    assert c.q_c[6] == pytest.approx(robot.lower[6] + LIMIT_MARGIN_RAD, abs=1e-9)
    assert c.tracking.state_violations == 0 and c.tracking.refused_commands == 0
    assert executor._follow(np.stack([c.q_c, q0]), np.zeros(2, dtype=bool))  # back, for the module's other tests


def test_after_a_missed_grasp_the_arm_backs_out_open_and_returns_to_its_start(lift):
    """``retry_missed``'s way back: the hand out along its way in with the fingers open, then the arm to where the
    episode began, every command within the limits."""
    from ecflow_opt.kinematics import frame_poses
    from ecflow_opt.sim.joint_executor import JointExecutor
    from ecflow_opt.sim.robosuite_experts import OPEN_M, TCP_FRAME, Leg

    executor = JointExecutor(lift, lambda scene: None)
    robot, c = executor.robot, executor.controller
    away = np.clip(executor.home + np.array([0.2, 0.15, 0.0, -0.2, 0.0, 0.2, 0.1]), robot.lower + 0.05,
                   robot.upper - 0.05)
    assert executor._follow(np.stack([c.q_c, away]), np.ones(2, dtype=bool))  # there, fingers closed
    out = frame_poses(robot, c.q_c, [TCP_FRAME])[0][:3, 3] + [0.0, 0.0, 0.05]
    assert executor._back_home(Leg(out, OPEN_M))
    np.testing.assert_allclose(c.q_c, executor.home, atol=1e-6)
    assert c.opening_c == OPEN_M and c.tracking.refused_commands == 0 and c.tracking.state_violations == 0


def test_a_retry_as_started_returns_the_fingers_half_open(lift):
    """``retry_as_started``: the way back ends with the fingers at the separation the episode began at (the Panda's
    half-open 4.2 cm, as every demo begins), commanded and measured, every command within the limits."""
    from ecflow_opt.kinematics import frame_poses
    from ecflow_opt.sim.joint_executor import JointExecutor, JointExecutorConfig
    from ecflow_opt.sim.robosuite_experts import OPEN_M, TCP_FRAME, Leg

    executor = JointExecutor(lift, lambda scene: None, JointExecutorConfig(retry_as_started=True))
    executor.start_separation = 0.042  # as a fresh episode begins (this module's scene is shared)
    c = executor.controller
    out = frame_poses(executor.robot, c.q_c, [TCP_FRAME])[0][:3, 3] + [0.0, 0.0, 0.03]
    assert executor._back_home(Leg(out, OPEN_M))
    assert c.opening_c == 0.042 and abs(lift.gripper_separation() - 0.042) < 0.003
    assert c.tracking.refused_commands == 0 and c.tracking.state_violations == 0
    executor._follow(np.stack([c.q_c, c.q_c]), np.zeros(2, dtype=bool))  # fingers open again, for the others


def test_a_stopped_plan_keeps_the_fingers_as_they_were_and_an_unreachable_grasp_fails_the_plan(lift):
    """A plan stopped while its fingers hold (a reflex mid-carry) settles with them closed, not as the plan would
    have ended (open: the carried can dropped, PickPlaceCan validation seed 28); a grasp whose target lies out of
    the arm's reach fails its plan (never closed, nothing moved) instead of ending the episode."""
    from ecflow_opt.sim.joint_executor import JointExecutor
    from ecflow_opt.sim.robosuite_experts import CLOSED_M

    executor = JointExecutor(lift, lambda scene: None)
    c = executor.controller
    q0 = c.q_c.copy()

    def stopped(trajectory, opening):  # a reflex at the plan's first tick, the fingers commanded closed there
        c.hold(1, opening(0.0))
        return False

    c.follow = stopped
    assert not executor._follow(np.stack([q0, q0 + 0.05]), np.array([True, True, False]))
    assert c.opening_c == CLOSED_M
    del c.follow
    far = np.array([0.0, 2.0, 0.1])
    assert not executor._grasp(far + [0.0, 0.0, 0.1], far, np.eye(3))
    assert executor.grasps == 0 and np.allclose(c.q_c, q0)
    executor._follow(np.stack([c.q_c, c.q_c]), np.zeros(2, dtype=bool))  # fingers open again, for the others


def test_a_plan_stopped_with_the_fingers_open_returns_the_arm_to_its_start(lift):
    """``retry_stopped``: a plan that failed with the fingers open (here a move stopped away from the start) ends
    with the arm back where the episode began, every command within the limits; one that failed holding
    something (fingers commanded closed) stays where it stopped; off, nothing moves after the failure."""
    from ecflow_opt.sim.joint_executor import JointExecutor, JointExecutorConfig

    for retry, closed, home in ((True, False, True), (True, True, False), (False, False, False)):
        executor = JointExecutor(lift, lambda scene: None, JointExecutorConfig(retry_stopped=retry))
        c = executor.controller
        away = executor.home + np.r_[0.1, -0.1, 0.0, 0.1, 0.0, 0.0, 0.0]

        def stopped(c=c, away=away, closed=closed, executor=executor):  # a plan whose move failed away from home
            executor._follow(np.stack([c.q_c, away]), np.full(2, closed))
            return False

        executor._plan_and_run = stopped
        assert not executor.plan_and_run()
        assert np.allclose(c.q_c, executor.home if home else away, atol=1e-6), (retry, closed)
        assert c.tracking.refused_commands == 0 and c.tracking.state_violations == 0
        executor._follow(np.stack([c.q_c, executor.home]), np.zeros(2, dtype=bool))  # back, open, for the others


def test_a_stopped_plan_retreats_straight_up_before_the_arm_returns(lift):
    """``retreat_up``: the retry of a plan stopped with the fingers open first raises the tool centre point
    ``approach_height_m`` straight up from where the plan stopped (the hand's rotation kept), then returns the
    arm to the start, every command within the limits."""
    from ecflow_opt.kinematics import frame_poses
    from ecflow_opt.sim.joint_executor import JointExecutor, JointExecutorConfig
    from ecflow_opt.sim.robosuite_experts import TCP_FRAME

    executor = JointExecutor(lift, lambda scene: None, JointExecutorConfig(retry_stopped=True, retreat_up=True))
    robot, c = executor.robot, executor.controller
    away = executor.home + np.r_[0.1, 0.1, 0.0, -0.1, 0.0, 0.0, 0.0]
    stopped_at, tcps = [], []
    c.on_tick = lambda ctl: tcps.append(frame_poses(robot, ctl.q_c, [TCP_FRAME])[0])

    def stopped():
        executor._follow(np.stack([c.q_c, away]), np.zeros(2, dtype=bool))
        stopped_at.append(len(tcps))
        return False

    executor._plan_and_run = stopped
    assert not executor.plan_and_run()
    start = tcps[stopped_at[0] - 1]
    rise = np.array([t[2, 3] - start[2, 3] for t in tcps[stopped_at[0]:]])
    top = tcps[stopped_at[0] + int(np.argmax(rise))]
    assert rise.max() == pytest.approx(executor.config.approach_height_m, abs=2e-3)
    np.testing.assert_allclose(top[:2, 3], start[:2, 3], atol=2e-3)  # straight up
    np.testing.assert_allclose(top[:3, :3], start[:3, :3], atol=1e-2)  # the hand's rotation kept
    np.testing.assert_allclose(c.q_c, executor.home, atol=1e-6)
    assert c.tracking.refused_commands == 0 and c.tracking.state_violations == 0
    c.on_tick = None


def test_a_plan_stopped_just_before_its_release_lets_go_only_with_release_on_stop(lift):
    """``release_on_stop``: a plan stopped, fingers closed, on its way to the last closed waypoint before the
    flow opens them opens them; stopped earlier, or with the option off, they stay closed."""
    from ecflow_opt.sim.joint_executor import JointExecutor, JointExecutorConfig
    from ecflow_opt.sim.robosuite_experts import CLOSED_M, OPEN_M

    closed = np.array([True, True, True, False, False])
    for release, heading, now, expected in ((True, 2, CLOSED_M, OPEN_M), (True, 1, CLOSED_M, CLOSED_M),
                                            (False, 2, CLOSED_M, CLOSED_M), (True, 4, OPEN_M, OPEN_M)):
        executor = JointExecutor(lift, lambda scene: None, JointExecutorConfig(release_on_stop=release))
        executor.controller.opening_c = now
        assert executor._stopped_opening(closed, heading, OPEN_M) == expected, (release, heading)


def test_a_grip_lost_opens_the_fingers_and_returns_the_arm_before_the_next_plan(lift):
    """``retry_lost``: a plan that would start with the gripper commanded closed on nothing (Lift's cube not
    held) asks for no flow: the fingers open where the hand is and the arm returns to where the episode began;
    with the fingers open nothing is lost."""
    from ecflow_opt.sim.joint_executor import JointExecutor, JointExecutorConfig
    from ecflow_opt.sim.robosuite_experts import CLOSED_M, OPEN_M

    def no_flow(scene):
        raise AssertionError("a lost grip asks for no flow")

    executor = JointExecutor(lift, no_flow, JointExecutorConfig(retry_lost=True))
    robot, c = executor.robot, executor.controller
    away = np.clip(executor.home + np.array([0.1, 0.1, 0.0, -0.1, 0.0, 0.1, 0.0]), robot.lower + 0.05,
                   robot.upper - 0.05)
    assert executor._follow(np.stack([c.q_c, away]), np.ones(2, dtype=bool))  # closed on nothing
    assert c.opening_c == CLOSED_M
    assert executor.plan_and_run() and executor.lost_grips == 1
    np.testing.assert_allclose(c.q_c, executor.home, atol=1e-6)
    assert c.opening_c == OPEN_M and c.tracking.refused_commands == 0
    assert not executor._lost() and executor.lost_grips == 1


def test_the_saturation_reflex_trips_earlier_only_with_a_motor_at_its_limit(lift):
    """``saturation_reflex``: an error past 0.006 rad trips the reflex on a saturated tick only; past 0.015 rad
    it trips either way; off, only the 0.015 rad level counts."""
    from ecflow_opt.sim.joint_control import REFLEX_ERROR_RAD, SATURATED_REFLEX_RAD, JointController

    c = JointController(lift)
    between = 0.5 * (SATURATED_REFLEX_RAD + REFLEX_ERROR_RAD)
    cases = [(between, True, True, True), (between, False, True, False), (between, True, False, False),
             (1.1 * REFLEX_ERROR_RAD, False, False, True), (0.9 * SATURATED_REFLEX_RAD, True, True, False)]
    for error, saturated, on, trips in cases:
        c.tracking.errors.append(np.array([0.0, -error, 0.0, 0.0, 0.0, 0.0, 0.0]))
        c.saturated, c.saturation_reflex = saturated, on
        assert c._pressed() is trips, (error, saturated, on)


def test_a_compliant_hold_softens_the_impedance_and_its_reflexes_alike(lift):
    """``hold_stiffness`` s: on ticks with the fingers commanded closed, K_p s ω² and K_d 2ζ√s ω (the damping ratio
    kept), and the reflexes trip at an error 1/s as large (the same contact force) up to the cap under the tracking
    bound; open, as in free space."""
    from ecflow_opt.dynamics import inverse_dynamics
    from ecflow_opt.sim.joint_control import REFLEX_CAP_RAD, REFLEX_ERROR_RAD, TRACKING_BOUND_RAD, JointController

    assert REFLEX_ERROR_RAD < REFLEX_CAP_RAD < TRACKING_BOUND_RAD

    with pytest.raises(InvalidInputError, match="hold_stiffness"):
        JointController(lift, hold_stiffness=0.0)
    s = 0.1
    c = JointController(lift, hold_stiffness=s)
    q, v = lift.joint_state()[:2]
    e, de, a = np.full(7, 0.01), np.full(7, -0.02), np.full(7, 0.3)
    expected = inverse_dynamics(lift.robot, q, v, a + s * c.kp * e + np.sqrt(s) * c.kd * de, lift.gripper_joints())
    np.testing.assert_allclose(c.torque(q + e, v + de, a, (q, v), s), expected, rtol=1e-12, atol=1e-12)
    state = lift.get_state()
    try:
        for opening, share in ((0.0, s), (0.08, 1.0)):
            assert c.send(c.q_c, np.zeros(7), np.zeros(7), opening) and c.compliance == share
    finally:
        lift.set_state(state)
    mild = 0.9  # 1/s larger thresholds below the cap
    for compliance, error, trips in ((mild, 0.98 * REFLEX_ERROR_RAD / mild, False),
                                     (mild, 1.02 * REFLEX_ERROR_RAD / mild, True),
                                     (1.0, 1.5 * REFLEX_ERROR_RAD, True), (1.0, 0.98 * REFLEX_ERROR_RAD, False),
                                     (s, 0.98 * REFLEX_CAP_RAD, False), (s, 1.02 * REFLEX_CAP_RAD, True)):
        c.compliance = compliance
        c.tracking.errors.append(np.r_[error, np.zeros(6)])
        assert c._pressed() is trips, (compliance, error)


def test_a_command_yielding_to_the_arm_stays_inside_the_limits(lift):
    """``_yield``: an arm pushed past joint 7's lower limit and past every velocity limit leaves the command
    ``YIELD_MARGIN_RAD`` inside the position limit and on the velocity limits, its acceleration kept."""
    from types import SimpleNamespace

    from ecflow_opt.sim.joint_control import YIELD_MARGIN_RAD, JointController

    c = JointController(lift)
    robot = lift.robot
    q, v, a = (np.array(x, dtype=float) for x in lift.joint_state())
    q[6] = robot.lower[6] - 1e-4
    c.a_c = np.full(7, 0.5)
    c.scene = SimpleNamespace(joint_state=lambda: (q, -2.0 * robot.velocity_limit, a))
    c._yield()
    assert c.q_c[6] == pytest.approx(robot.lower[6] + YIELD_MARGIN_RAD)
    np.testing.assert_allclose(c.v_c, -robot.velocity_limit)
    np.testing.assert_allclose(c.a_c, 0.5)
    np.testing.assert_allclose(c.q_c[:6], np.clip(q[:6], robot.lower[:6] + YIELD_MARGIN_RAD,
                                                  robot.upper[:6] - YIELD_MARGIN_RAD))
