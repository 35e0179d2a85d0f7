# Pick and place (Niku / Mittal 3-5-3): start, lift-off, set-down, goal. Position, velocity and
# acceleration continuous at lift-off and set-down; at rest at start and goal. Units: deg, s.
#   traj-plan plan examples/poly353.yaml --plot poly353.png
method: poly353
joint_names: [joint1, joint2]
waypoints:
  - {positions: [0.0, 0.0], time: 0.0}
  - {positions: [10.0, 5.0], time: 1.0}
  - {positions: [80.0, 45.0], time: 4.0}
  - {positions: [90.0, 50.0], time: 5.0}
