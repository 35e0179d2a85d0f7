cmake_minimum_required(VERSION 3.16)
project(traj_node_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/CartesianSegment.msg"
  "action/ExecuteCartesian.action"
  "srv/PlanTrajectory.srv"
  "srv/PlanCartesian.srv"
  DEPENDENCIES builtin_interfaces geometry_msgs sensor_msgs trajectory_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
