cmake_minimum_required(VERSION 3.16)
project(excavator_interfaces C CXX)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TaskTrajectory.msg"
  "msg/LoadGoal.msg"
  "msg/PayloadStatus.msg"
  "msg/SoilStatus.msg"
  "msg/HeightMap.msg"
  "msg/ControlStatus.msg"
  "msg/Clearance.msg"
  "msg/TeleopCommand.msg"
  "msg/Obstacles.msg"
  "srv/PlanLoad.srv"
  "srv/LearnFromBag.srv"
  "srv/ListPrimitives.srv"
  "srv/SetTruckPose.srv"
  "srv/SetObstacles.srv"
  "action/LoadTruck.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
