# Spong ch. 5: minimum-time bang-bang (triangle velocity) rest to rest under the acceleration
# limit. joint1 is the slowest (switch at sqrt(1.0 / 2.0) = 0.707 s, end at 1.414 s); the others
# are synchronised to the same duration with smaller accelerations. Units: rad, s.
#   traj-plan plan examples/bangbang.yaml
method: bangbang
joint_names: [joint1, joint2, joint3]
waypoints:
  - {positions: [0.0, 0.0, 0.0]}
  - {positions: [1.0, -0.5, 0.25]}
limits: {max_velocity: [2.0, 2.0, 2.0], max_acceleration: [2.0, 2.0, 2.0]}
