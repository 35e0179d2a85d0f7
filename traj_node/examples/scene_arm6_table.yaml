# Scene of examples/collision_free_arm6.yaml: the 6-DoF arm (urdf/arm6_collision.urdf) on a
# table, reaching from one side of a box to the other. Poses in base_link.
frame: base_link
padding: 0.01
resolution: 0.005
disable_collisions:
  - [base_link, table]  # the base stands on the table
obstacles:
  - {name: table, type: box, size: [1.6, 1.6, 0.04], position: [0.3, 0.0, -0.02]}
  - {name: box, type: box, size: [0.3, 0.1, 0.45], position: [0.5, 0.0, 0.225]}
