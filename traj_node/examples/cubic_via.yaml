# Cubic segments through via points (Craig 7.3 / Mittal eq. 7.14 velocity heuristic: zero where
# the slope changes sign, else the mean of the adjacent slopes). Units: deg, s.
#   traj-plan plan examples/cubic_via.yaml --plot cubic_via.png
method: cubic
joint_names: [shoulder, elbow]
waypoints:
  - {positions: [10.0, 0.0], time: 0.0}
  - {positions: [40.0, 20.0], time: 2.0}
  - {positions: [30.0, 40.0], time: 4.0}
  - {positions: [90.0, 45.0], time: 6.0}
options: {via_velocity: heuristic}
