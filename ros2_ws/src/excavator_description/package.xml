<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>excavator_description</name>
  <version>0.1.0</version>
  <description>The one MJCF model of the 20 t backhoe, its truck and site, and the kinematics core.</description>
  <maintainer email="maintainers@excavator-autonomy.org">Excavator autonomy maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <!-- pip only, pinned in requirements.txt (installed as the pinned wheel, not through rosdep): mujoco (the URDF generator reads the compiled MJCF) -->
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
