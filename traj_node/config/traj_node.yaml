# traj_node --ros-args --params-file config/traj_node.yaml
# (ros2 run traj_node traj_node --ros-args --params-file ... on a real install)
/**:
  ros__parameters:
    joint_names: [j1, j2, j3]          # required; setpoint column order
    control_rate: 100.0                # Hz (read-only)
    method: ruckig                     # goals without times
    timed_method: quintic              # goals with time_from_start
    max_velocity: [1.0, 1.0, 1.5]      # rad/s; overrides <limit velocity> of robot_description
    max_acceleration: [4.0, 4.0, 6.0]  # rad/s^2 (not in URDF, as in MoveIt's joint_limits.yaml)
    max_jerk: [40.0, 40.0, 60.0]       # rad/s^3
    # Or in the ros2_control / MoveIt format (node max_* > joint_limits.* > file > URDF):
    # joint_limits_file: config/ur_joint_limits.yaml
    # joint_limits:
    #   j1: {has_velocity_limits: true, max_velocity: 1.0, has_acceleration_limits: true,
    #        max_acceleration: 4.0, has_jerk_limits: true, max_jerk: 40.0}
    velocity_scaling: 1.0              # (0, 1]
    acceleration_scaling: 1.0          # (0, 1], also scales jerk
    setpoint_type: joint_state         # joint_state | joint_trajectory | float64_multi_array
    joint_states_topic: joint_states
    publish_trajectory: true
    trajectory_period: 0.0             # s, 0 = the plan's knots (exact for a quintic-interpolating controller)
    initial_positions: [0.0, 0.0, 0.0] # start state while no joint_states arrive
    scale_infeasible_timing: false     # true: slow down timed goals that break a limit
    simulate: false                    # true: a simulated robot publishes joint_states
    max_goal_points: 10000
    realtime_priority: 0               # 1..99: SCHED_FIFO for the streaming thread (read-only)
    # Cartesian goals (need robot_description, base_link, tip_link):
    robot_description: ''
    base_link: ''
    tip_link: ''
    max_linear_velocity: 0.25          # alias of cartesian_limits.max_trans_vel (Pilz)
    max_linear_acceleration: 1.0       # alias of cartesian_limits.max_trans_acc
    max_angular_velocity: 1.0          # alias of cartesian_limits.max_rot_vel
    max_angular_acceleration: 4.0
    blend_radius: 0.0
    cartesian_time_law: quintic
