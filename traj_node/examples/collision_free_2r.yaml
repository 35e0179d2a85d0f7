# The planar 2R arm around a block (Spong ch. 5: a collision-free path between two
# configurations). The straight joint-space line sweeps link2 through the block; method
# collision_free finds a path around it in C-space (OMPL RRT-Connect, shortcut), times it
# with ruckig under the limits and checks the timed trajectory against the scene.
#   traj-plan plan examples/collision_free_2r.yaml --plot-scene 2r.png --plot-cspace cspace.png
method: collision_free
joint_names: [alpha, beta]
robot: {urdf: ../urdf/planar_2r_collision.urdf, base_link: base_link}
scene: scene_planar_2r.yaml
waypoints:
  - {positions: [-1.2, 0.6]}
  - {positions: [1.2, -0.6]}
limits: {max_velocity: 2.0, max_acceleration: 4.0, max_jerk: 20.0}
options: {seed: 1, time_budget: 10.0}
