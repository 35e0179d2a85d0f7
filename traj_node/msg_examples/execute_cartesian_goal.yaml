# traj_node_interfaces/action/ExecuteCartesian -> /traj_node/execute_cartesian
# ros2 action send_goal --feedback /traj_node/execute_cartesian \
#   traj_node_interfaces/action/ExecuteCartesian "$(cat execute_cartesian_goal.yaml)"
# For the planar 2R arm of urdf/planar_2r.urdf (joints alpha, beta; tip_link tool), from its
# start at alpha 0.3, beta 1.2: a line to (0.65, 0.3), half a circle through (0.5, 0.45), a
# quarter circle about (0.5, 0.3) counter-clockwise about +z, then a line to a pose of the arm.
# type: 0 LIN, 1 CIRC_INTERIM (circ_point on the arc), 2 CIRC_CENTER (circ_point the centre).
# An all-zero orientation keeps the previous one; blend_radius (m) rounds the corner into the
# next segment (0 stops there; the last segment's must be 0).
frame_id: base_link          # empty means base_link; any other frame is rejected
segments:
  - type: 0
    pose: {position: {x: 0.65, y: 0.3, z: 0.0}, orientation: {x: 0.0, y: 0.0, z: 0.0, w: 0.0}}
    blend_radius: 0.0
  - type: 1
    pose: {position: {x: 0.35, y: 0.3, z: 0.0}, orientation: {x: 0.0, y: 0.0, z: 0.0, w: 0.0}}
    circ_point: {x: 0.5, y: 0.45, z: 0.0}
    blend_radius: 0.0
  - type: 2
    pose: {position: {x: 0.5, y: 0.15, z: 0.0}, orientation: {x: 0.0, y: 0.0, z: 0.0, w: 0.0}}
    circ_point: {x: 0.5, y: 0.3, z: 0.0}
    circ_axis: {x: 0.0, y: 0.0, z: 1.0}
    blend_radius: 0.0
  - type: 0
    pose:
      position: {x: 0.425611, y: 0.396498, z: 0.0}
      orientation: {x: 0.0, y: 0.0, z: 0.751280, w: 0.659983}  # alpha -0.2, beta 1.9
    blend_radius: 0.0
time_law: ""                 # empty: the node's cartesian_time_law
velocity_scaling: 0.5        # of the node's Cartesian limits, in (0, 1]; 0 means 1
acceleration_scaling: 0.5
