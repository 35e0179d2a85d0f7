# A circular arc (CIRC) through an interim point, orientation kept.
robot: {urdf: ../urdf/arm6.urdf, base_link: base_link, tip_link: tool0}
start_positions: [0.0, -1.2, 1.5, -1.87, -1.5708, 0.0]
segments:
  - {type: circle, interim: {position: [-0.55, -0.23, 0.343]}, pose: {position: [-0.45, -0.25, 0.343]}}
limits: {max_linear_velocity: 0.2, max_linear_acceleration: 1.0, max_angular_velocity: 1.0,
         max_angular_acceleration: 4.0}
time_law: lspb
