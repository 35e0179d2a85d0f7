# Time-optimal timing (toppra) of a smooth path through four waypoints of a 6-joint arm under
# joint velocity and acceleration limits. Units: rad, s.
#   traj-plan plan examples/topp.yaml --plot topp.png
method: topp
joint_names: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint,
              wrist_3_joint]
waypoints:
  - {positions: [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]}
  - {positions: [0.5, -1.3, 1.3, -1.4, -1.57, 0.4]}
  - {positions: [1.0, -1.1, 1.0, -1.2, -1.4, 0.8]}
  - {positions: [1.2, -1.0, 0.8, -1.0, -1.2, 1.0]}
limits:
  max_velocity: [2.0, 2.0, 3.0, 3.0, 3.0, 3.0]
  max_acceleration: [4.0, 4.0, 6.0, 6.0, 6.0, 6.0]
