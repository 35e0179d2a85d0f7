# Scene of examples/collision_free_2r.yaml: one block between the start and the goal of the
# planar 2R arm (urdf/planar_2r_collision.urdf). Poses in base_link; the arm moves in z = 0.
frame: base_link
padding: 0.01           # m grown onto every link shape
resolution: 0.005       # m: no link point moves more than this between two checks
obstacles:
  - {name: block, type: box, size: [0.2, 0.2, 0.5], position: [0.75, 0.0, 0.0]}
