# control_msgs/action/FollowJointTrajectory -> /traj_node/follow_joint_trajectory
# ros2 action send_goal --feedback /traj_node/follow_joint_trajectory \
#   control_msgs/action/FollowJointTrajectory "$(cat follow_joint_trajectory_goal.yaml)"
# Every joint named (allow_partial_joints_goal is false); all times zero: the node times the
# goal with its `method`. The goal succeeds once joint_states are within 0.01 rad of the end.
trajectory:
  joint_names: [j1, j2, j3]
  points:
    - {positions: [0.5, -0.3, 0.2], time_from_start: {sec: 0, nanosec: 0}}
    - {positions: [0.1, 0.4, -0.3], time_from_start: {sec: 0, nanosec: 0}}
path_tolerance:
  - {name: j1, position: 0.25}
  - {name: j2, position: 0.25}
  - {name: j3, position: 0.25}
goal_tolerance:
  - {name: j1, position: 0.01}
  - {name: j2, position: 0.01}
  - {name: j3, position: 0.01}
goal_time_tolerance: {sec: 1, nanosec: 0}
