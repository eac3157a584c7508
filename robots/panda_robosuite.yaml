# The Franka Panda as robosuite 1.5 models it (robot "Panda", its default "PandaGripper", on a fixed mount).
# Kinematics and dynamics are read from the compiled MuJoCo model of the task's scene
# (ecflow_opt.sim.robosuite_scene), so they equal the simulator's; position limits are its MJCF joint ranges,
# which are Franka's published ones. Motion limits: the Panda's published figures, as in franka.yaml.
name: panda_robosuite
source:
  mjcf:
    suite: robosuite                   # compiled from a robosuite scene, not from a file
    root_body: robot0_base
    rendered_groups: [1, 2]            # group 0 holds the collision geoms, which robosuite does not show
eef_frame: robot0_right_hand
gripper:
  joints: [gripper0_right_finger_joint1, gripper0_right_finger_joint2]
  reference: [0.04, -0.04]             # fingers fully open in the arm model (m)
limits_from: franka
