# Linear segments with parabolic blends through via points (Craig 7.3, Mittal 7.2.3): blend
# acceleration 50 deg/s^2 at every point. The path passes the start and goal exactly and blends
# near the vias. Units: deg, s.
#   traj-plan plan examples/lspb_via.yaml --plot lspb_via.png
method: lspb_via
joint_names: [joint1, joint2]
waypoints:
  - {positions: [10.0, 0.0], time: 0.0}
  - {positions: [35.0, 20.0], time: 2.0}
  - {positions: [25.0, 40.0], time: 4.0}
  - {positions: [10.0, 30.0], time: 7.0}
options: {acceleration: 50.0}
