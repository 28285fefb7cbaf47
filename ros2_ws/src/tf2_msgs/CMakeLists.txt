# tf2_msgs built in this workspace, because no pip wheel of it exists for the ROS 2 wheels we run.
# The definitions are upstream's, unchanged (ros2/geometry2, branch jazzy, tf2_msgs 0.36.x; see
# README.md), so that the type names and hashes are upstream's: tf2_msgs/msg/TFMessage is what
# Foxglove, RViz and ros2 bag expect on /tf and /tf_static.
cmake_minimum_required(VERSION 3.16)
project(tf2_msgs C CXX)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TF2Error.msg"
  "msg/TFMessage.msg"
  "srv/FrameGraph.srv"
  "action/LookupTransform.action"
  DEPENDENCIES builtin_interfaces geometry_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
