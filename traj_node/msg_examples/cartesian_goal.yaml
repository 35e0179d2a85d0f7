# geometry_msgs/PoseArray -> /traj_node/cartesian_goal  (frame_id must be the base_link parameter)
# For the planar 2R arm of urdf/planar_2r.urdf (joints alpha, beta; tip_link tool).
header: {frame_id: base_link}
poses:
  - position: {x: 0.6, y: 0.5, z: 0.0}
    orientation: {x: 0.0, y: 0.0, z: 0.7071067811865476, w: 0.7071067811865476}
