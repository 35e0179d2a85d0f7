# Jerk-limited time-optimal motion of a 6-joint arm (ruckig) from a state in motion (non-zero
# velocity and acceleration) through one via point to a goal at rest. Waypoint times are left
# to the planner. Units: rad, s.
#   traj-plan plan examples/ruckig.yaml --plot ruckig.png
method: ruckig
joint_names: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint, wrist_2_joint,
              wrist_3_joint]
waypoints:
  - positions: [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]
    velocities: [0.2, 0.0, -0.1, 0.0, 0.0, 0.3]
    accelerations: [0.0, 0.5, 0.0, 0.0, 0.0, 0.0]
  - positions: [0.6, -1.2, 1.2, -1.3, -1.57, 0.5]
  - positions: [1.2, -1.0, 0.8, -1.0, -1.2, 1.0]
    velocities: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
limits:
  max_velocity: [2.0, 2.0, 3.0, 3.0, 3.0, 3.0]
  max_acceleration: [4.0, 4.0, 6.0, 6.0, 6.0, 6.0]
  max_jerk: [20.0, 20.0, 30.0, 30.0, 30.0, 30.0]
options: {synchronization: time}
