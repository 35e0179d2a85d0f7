# trajectory_msgs/JointTrajectory -> /traj_node/joint_goal
# One point: sent while a goal runs, the node retargets from the commanded state (continuous).
joint_names: [j1, j2, j3]
points:
  - {positions: [0.8, 0.6, -0.6], time_from_start: {sec: 0, nanosec: 0}}
