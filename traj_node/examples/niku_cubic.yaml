# Niku, Introduction to Robotics 3e, ch. 7: a joint moves from 30 deg to 75 deg in 5 s, at rest at
# both ends. Cubic: q(t) = 30 + 5.4 t^2 - 0.72 t^3 (deg), so q(1..4 s) = 34.68, 45.84, 59.16, 70.32.
# Peaks: 13.5 deg/s at 2.5 s, 10.8 deg/s^2 at the ends: inside the limits below.
#   traj-plan plan examples/niku_cubic.yaml --times 1,2,3,4
method: cubic
joint_names: [joint1]
waypoints:
  - {positions: [30.0], velocities: [0.0], time: 0.0}
  - {positions: [75.0], velocities: [0.0], time: 5.0}
limits: {max_velocity: [20.0], max_acceleration: [20.0]}
