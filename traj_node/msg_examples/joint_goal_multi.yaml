# trajectory_msgs/JointTrajectory -> /traj_node/joint_goal
# ros2 topic pub --once /traj_node/joint_goal trajectory_msgs/msg/JointTrajectory "$(cat joint_goal_multi.yaml)"
# All time_from_start zero: the node times it from the limits with its `method` (ruckig).
joint_names: [j1, j2, j3]
points:
  - {positions: [0.6, -0.4, 0.3], time_from_start: {sec: 0, nanosec: 0}}
  - {positions: [1.0, 0.2, -0.5], time_from_start: {sec: 0, nanosec: 0}}
  - {positions: [0.2, 0.5, 0.0], time_from_start: {sec: 0, nanosec: 0}}
