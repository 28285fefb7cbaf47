<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>excavator_sim</name>
  <version>0.1.0</version>
  <description>MuJoCo bridge: physics, granular payload, planar lasers and stereo camera.</description>
  <maintainer email="maintainers@excavator-autonomy.org">Excavator autonomy maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>excavator_interfaces</exec_depend>
  <exec_depend>excavator_description</exec_depend>
  <exec_depend>excavator_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <!-- pip only, pinned in requirements.txt (installed as the pinned wheel, not through rosdep): mujoco (physics, lasers, rendering) -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
