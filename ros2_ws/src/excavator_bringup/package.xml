<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>excavator_bringup</name>
  <version>0.1.0</version>
  <description>The autonomous truck load end to end: orchestration, metrics, plots, video, evaluation.</description>
  <maintainer email="maintainers@excavator-autonomy.org">Excavator autonomy maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>excavator_interfaces</exec_depend>
  <exec_depend>excavator_description</exec_depend>
  <exec_depend>excavator_common</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- The simulator is not a dependency: run.gif is rendered by its render_gif when it is
       installed (the main job runs against it), and skipped otherwise. -->
  <exec_depend>excavator_dmp_planner</exec_depend>
  <exec_depend>excavator_perception</exec_depend>  <!-- evaluate_obstacles: the goal oracle -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
