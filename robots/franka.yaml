# Franka Emika Panda, 7-DoF arm; the two finger joints are the gripper (not arm joints).
name: franka
source:
  urdf:
    share: example-robot-data          # cmeel data package shipped by the example-robot-data wheel
    path: robots/panda_description/urdf/panda.urdf
eef_frame: panda_hand_tcp              # tool centre point between the fingertips
gripper:
  joints: [panda_finger_joint1, panda_finger_joint2]
  reference: [0.04, 0.04]              # finger links are fixed fully open in the arm model (m)
limits:
  source: >-
    Franka Control Interface documentation, "Robot and interface specifications", limits for Panda:
    joint velocity (rad/s), acceleration (rad/s^2) and jerk (rad/s^3) per joint.
  velocity: [2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100]
  acceleration: [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]
  jerk: [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0]
