# Mittal & Nagrath Example 7.4: a joint moves pi rad in 10 s with a blend acceleration of
# 0.35 rad/s^2 (trapezoidal velocity; blend time 5 - sqrt(12.25 - 1.4 pi)/0.7 = 0.997 s).
# joint2 moves back by 1 rad on the same clock with the same blend acceleration.
#   traj-plan plan examples/lspb.yaml --dt 1
method: lspb
joint_names: [joint1, joint2]
waypoints:
  - {positions: [0.0, 0.5], time: 0.0}
  - {positions: [3.141592653589793, -0.5], time: 10.0}
options: {acceleration: [0.35, 0.35]}
limits: {max_velocity: [1.5, 1.5], max_acceleration: [0.4, 0.4]}
