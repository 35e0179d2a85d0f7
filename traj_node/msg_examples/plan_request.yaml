# traj_node_interfaces/srv/PlanTrajectory -> /traj_node/plan (plans, never moves)
# ros2 service call /traj_node/plan traj_node_interfaces/srv/PlanTrajectory "$(cat plan_request.yaml)"
# Timed waypoints planned by `quintic` from the commanded state; the response carries the
# plan's knots with positions, velocities and accelerations.
goal:
  joint_names: [j1, j2, j3]
  points:
    - {positions: [0.3, -0.2, 0.1], time_from_start: {sec: 1, nanosec: 0}}
    - {positions: [0.6, 0.1, -0.2], time_from_start: {sec: 2, nanosec: 500000000}}
method: quintic
