# The 6-DoF arm on a table reaching past a box: the tool 0.2 m above the table at
# y = -0.35 m, then at y = +0.35 m, on either side of a 0.45 m tall box. Turning the
# shoulder alone (the straight joint-space line) drives the forearm through the box.
#   traj-plan plan examples/collision_free_arm6.yaml --plot-scene arm6.png
method: collision_free
joint_names: [shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint,
              wrist_2_joint, wrist_3_joint]
robot: {urdf: ../urdf/arm6_collision.urdf, base_link: base_link}
scene: scene_arm6_table.yaml
waypoints:
  - {positions: [-0.391, -2.031, -1.782, -0.9, 1.571, -1.961]}
  - {positions: [0.831, -2.031, -1.782, -0.9, 1.571, -0.74]}
limits: {max_velocity: 1.5, max_acceleration: 4.0, max_jerk: 30.0}
options: {seed: 3, time_budget: 10.0}
