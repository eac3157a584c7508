# Rethink Robotics Sawyer as modelled in Meta-World 3 (MuJoCo). Kinematics are read from the compiled
# MuJoCo model so they equal the simulator's; position limits are the MJCF joint ranges.
name: sawyer
source:
  mjcf:
    package: metaworld
    path: assets/sawyer_xyz/sawyer_reach_v3.xml
    root_body: base
eef_frame: hand                        # Meta-World's end-effector body (get_endeff_pos)
gripper:
  joints: [r_close, l_close]
  reference: [0.0, 0.0]                # finger pads fixed at the model's rest opening (m)
limits:
  source: >-
    Velocity: Rethink Robotics sawyer_robot URDF (sawyer_description) joint velocity limits, rad/s.
    Acceleration and jerk are not published by the vendor: the figures below are conservative
    ecflow_opt choices (acceleration rad/s^2, jerk = 100 x acceleration per second, rad/s^3).
  velocity: [1.74, 1.328, 1.957, 1.957, 3.485, 3.485, 4.545]
  acceleration: [3.5, 2.5, 5.0, 5.0, 5.0, 5.0, 5.0]
  jerk: [350.0, 250.0, 500.0, 500.0, 500.0, 500.0, 500.0]
