# Three lines with blended corners (no stop at the corners) and a ruckig (jerk-limited) time law.
robot: {urdf: ../urdf/arm6.urdf, base_link: base_link, tip_link: tool0}
start_positions: [0.0, -1.2, 1.5, -1.87, -1.5708, 0.0]
segments:
  - {type: line, pose: {position: [-0.52, -0.13, 0.343]}, blend_radius: 0.03}
  - {type: line, pose: {position: [-0.52, -0.30, 0.343]}, blend_radius: 0.03}
  - {type: line, pose: {position: [-0.42, -0.30, 0.28]}}
limits: {max_linear_velocity: 0.25, max_linear_acceleration: 1.0, max_angular_velocity: 1.0,
         max_angular_acceleration: 4.0, max_linear_jerk: 10.0, max_angular_jerk: 40.0}
time_law: ruckig
