# trajectory_msgs/JointTrajectory -> /traj_node/joint_goal
# Given times are honoured (timed_method, default quintic) and checked against the limits.
joint_names: [j1, j2, j3]
points:
  - {positions: [-0.3, 0.0, 0.4], time_from_start: {sec: 1, nanosec: 500000000}}
  - {positions: [0.0, -0.3, 0.0], time_from_start: {sec: 3, nanosec: 0}}
