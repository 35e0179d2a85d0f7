# traj_node_interfaces/srv/PlanCartesian -> /traj_node/plan_cartesian (plans, never moves)
# ros2 service call /traj_node/plan_cartesian traj_node_interfaces/srv/PlanCartesian \
#   "$(cat plan_cartesian_request.yaml)"
# For the planar 2R arm of urdf/planar_2r.urdf (joints alpha, beta; tip_link tool): a line and
# a circle through circ_point, blended (0.05 m) at the corner, from the start state given
# (empty `start`: the commanded state). The response carries success, an ExecuteCartesian
# error code, the failing sample and pose, and the plan's knots with positions, velocities and
# accelerations.
frame_id: base_link
segments:
  - type: 0                  # LIN
    pose: {position: {x: 0.65, y: 0.3, z: 0.0}, orientation: {x: 0.0, y: 0.0, z: 0.0, w: 0.0}}
    blend_radius: 0.05
  - type: 1                  # CIRC_INTERIM
    pose: {position: {x: 0.35, y: 0.3, z: 0.0}, orientation: {x: 0.0, y: 0.0, z: 0.0, w: 0.0}}
    circ_point: {x: 0.5, y: 0.45, z: 0.0}
    blend_radius: 0.0
time_law: quintic
velocity_scaling: 1.0
acceleration_scaling: 1.0
start:
  name: [alpha, beta]
  position: [0.3, 1.2]       # velocities are not read: the plan starts at rest here
