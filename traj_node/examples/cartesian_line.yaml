# A straight line (LIN) on the UR5e-like arm (urdf/arm6.urdf), turning the tool by
# 0.3 rad about its own z on the way.  traj-plan cartesian examples/cartesian_line.yaml --dt 0.05
robot: {urdf: ../urdf/arm6.urdf, base_link: base_link, tip_link: tool0}
start_positions: [0.0, -1.2, 1.5, -1.87, -1.5708, 0.0]
segments:
  - {type: line, pose: {position: [-0.50, -0.30, 0.25], orientation: [0.804835, 0.593498, 0.000322, 0.000235]}}
limits: {max_linear_velocity: 0.25, max_linear_acceleration: 1.0, max_angular_velocity: 1.0,
         max_angular_acceleration: 4.0}
time_law: quintic
