<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>excavator_perception</name>
  <version>0.1.0</version>
  <description>Dump truck pose and dump goal from planar lasers and stereo.</description>
  <maintainer email="maintainers@excavator-autonomy.org">Excavator autonomy maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>excavator_interfaces</exec_depend>
  <exec_depend>excavator_description</exec_depend>
  <exec_depend>excavator_common</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- From pip (requirements.txt): opencv-python-headless (SGBM), open3d (RANSAC, ICP). -->
  <exec_depend>python3-opencv</exec_depend>
  <!-- The core tests make their data with the simulator's scene and sensors. -->
  <!-- pip only, pinned in requirements.txt (installed as the pinned wheel, not through rosdep): mujoco (the truck model from the scene MJCF) -->
  <test_depend>excavator_sim</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
