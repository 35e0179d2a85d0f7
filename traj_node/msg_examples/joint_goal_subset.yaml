# trajectory_msgs/JointTrajectory -> /traj_node/joint_goal
# A subset of the joints, in any order: the others hold their commanded position.
header: {stamp: {sec: 0, nanosec: 0}, frame_id: ''}
joint_names: [j3, j1]
points:
  - {positions: [0.25, -0.25], time_from_start: {sec: 0, nanosec: 0}}
