# One polynomial through all waypoints, at rest (zero velocity and acceleration) at both ends:
# degree N + 3 = 8 for these 5 points. Units: rad, s.
#   traj-plan plan examples/polynomial.yaml --times 0,1,2,3,4
method: polynomial
joint_names: [joint1]
waypoints:
  - {positions: [0.0], time: 0.0}
  - {positions: [0.4], time: 1.0}
  - {positions: [1.0], time: 2.0}
  - {positions: [0.8], time: 3.0}
  - {positions: [1.2], time: 4.0}
