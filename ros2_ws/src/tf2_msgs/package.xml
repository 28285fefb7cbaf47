<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tf2_msgs</name>
  <version>0.36.0</version>
  <description>
    Upstream's tf2_msgs interfaces (ros2/geometry2, jazzy), built in this workspace because the
    ROS 2 wheels have none: TFMessage for /tf and /tf_static, TF2Error, FrameGraph and the
    LookupTransform action. The definitions are copied unchanged.
  </description>
  <maintainer email="maintainers@excavator-autonomy.org">Excavator autonomy maintainers</maintainer>
  <license>BSD-3-Clause</license>
  <author>Eitan Marder-Eppstein</author>
  <url type="repository">https://github.com/ros2/geometry2/tree/jazzy/tf2_msgs</url>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>action_msgs</depend>
  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
