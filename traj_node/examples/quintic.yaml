# Niku ch. 7: quintic 30 deg -> 75 deg in 5 s with start acceleration 5 and end acceleration
# -5 deg/s^2 (joint1): q(t) = 30 + 2.5 t^2 + 1.6 t^3 - 0.58 t^4 + 0.0464 t^5 (deg).
# joint2 is a rest-to-rest quintic 0 -> 10 deg on the same clock.
#   traj-plan plan examples/quintic.yaml --dt 0.5 --format csv
method: quintic
joint_names: [joint1, joint2]
waypoints:
  - {positions: [30.0, 0.0], velocities: [0.0, 0.0], accelerations: [5.0, 0.0], time: 0.0}
  - {positions: [75.0, 10.0], velocities: [0.0, 0.0], accelerations: [-5.0, 0.0], time: 5.0}
limits: {max_velocity: [30.0, 30.0], max_acceleration: [30.0, 30.0]}
