<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>excavator_foxglove</name>
  <version>0.1.0</version>
  <description>The graph live in Foxglove: every topic over the Foxglove WebSocket protocol, as CDR with ros2msg schemas.</description>
  <maintainer email="maintainers@excavator-autonomy.org">Excavator autonomy maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>excavator_common</exec_depend>
  <!-- bagio builds the ros2msg schemas, as it does for MCAP; recorder's QoS and type helpers -->
  <exec_depend>excavator_bags</exec_depend>
  <!-- foxglove-sdk (PyPI, no rosdep key): the WebSocket server; pinned in requirements.txt -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
