<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>excavator_bags</name>
  <version>0.1.0</version>
  <description>rosbag2 I/O: MCAP/sqlite3 reading with recovery, MCAP writing, record and play.</description>
  <maintainer email="maintainers@excavator-autonomy.org">Excavator autonomy maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>excavator_common</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <!-- rosbags (PyPI) reads and writes the bags; pinned in requirements.txt -->
  <exec_depend>python3-yaml</exec_depend>
  <!-- pip only, pinned in requirements.txt (installed as the pinned wheel, not through rosdep): rosbags (rosbag2 reading and writing without rosbag2) -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
