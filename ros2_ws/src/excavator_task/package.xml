<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>excavator_task</name>
  <version>0.1.0</version>
  <description>The truck load as a ROS 2 action (excavator/load_truck): perceive, load, dump, return, pass by pass; cancel stops the arm.</description>
  <maintainer email="maintainers@excavator-autonomy.org">Excavator autonomy maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>action_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>excavator_common</exec_depend>
  <exec_depend>excavator_interfaces</exec_depend>
  <exec_depend>excavator_control</exec_depend>
  <exec_depend>excavator_description</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
