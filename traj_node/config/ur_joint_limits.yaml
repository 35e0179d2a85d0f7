# Joint limits of a UR-like 6-DoF arm in the ros2_control / MoveIt joint_limits.yaml format.
# Velocity and position ranges as a UR5e's (180 deg/s on every joint; +-360 deg, the elbow
# +-180 deg); acceleration and jerk are conservative choices of this example, not the robot's.
# Use it with: traj_node --ros-args -p joint_limits_file:=config/ur_joint_limits.yaml \
#   -p joint_names:="[shoulder_pan_joint, shoulder_lift_joint, elbow_joint, wrist_1_joint,
#                     wrist_2_joint, wrist_3_joint]"
# Node parameters max_velocity / max_acceleration / max_jerk and joint_limits.<joint>.*
# parameters override it; it overrides the URDF (robot_description).
joint_limits:
  shoulder_pan_joint:
    has_position_limits: true
    min_position: -6.283185307179586
    max_position: 6.283185307179586
    has_velocity_limits: true
    max_velocity: 3.141592653589793
    has_acceleration_limits: true
    max_acceleration: 5.0
    has_jerk_limits: true
    max_jerk: 50.0
    has_effort_limits: true
    max_effort: 150.0
  shoulder_lift_joint:
    has_position_limits: true
    min_position: -6.283185307179586
    max_position: 6.283185307179586
    has_velocity_limits: true
    max_velocity: 3.141592653589793
    has_acceleration_limits: true
    max_acceleration: 5.0
    has_jerk_limits: true
    max_jerk: 50.0
    has_effort_limits: true
    max_effort: 150.0
  elbow_joint:
    has_position_limits: true
    min_position: -3.141592653589793
    max_position: 3.141592653589793
    has_velocity_limits: true
    max_velocity: 3.141592653589793
    has_acceleration_limits: true
    max_acceleration: 5.0
    has_jerk_limits: true
    max_jerk: 50.0
    has_effort_limits: true
    max_effort: 150.0
  wrist_1_joint:
    has_position_limits: true
    min_position: -6.283185307179586
    max_position: 6.283185307179586
    has_velocity_limits: true
    max_velocity: 3.141592653589793
    has_acceleration_limits: true
    max_acceleration: 5.0
    has_jerk_limits: true
    max_jerk: 50.0
    has_effort_limits: true
    max_effort: 28.0
  wrist_2_joint:
    has_position_limits: true
    min_position: -6.283185307179586
    max_position: 6.283185307179586
    has_velocity_limits: true
    max_velocity: 3.141592653589793
    has_acceleration_limits: true
    max_acceleration: 5.0
    has_jerk_limits: true
    max_jerk: 50.0
    has_effort_limits: true
    max_effort: 28.0
  wrist_3_joint:
    has_position_limits: true
    min_position: -6.283185307179586
    max_position: 6.283185307179586
    has_velocity_limits: true
    max_velocity: 3.141592653589793
    has_acceleration_limits: true
    max_acceleration: 5.0
    has_jerk_limits: true
    max_jerk: 50.0
    has_effort_limits: true
    max_effort: 28.0
