<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>seditor_ros</name>
  <version>0.1.0</version>
  <description>
    A learned safety shield for ROS 2 robots: the SEditor safety-editor policy edits proposed
    velocity commands into safe ones. Includes the MuJoCo Safety-Gym world and its bridge,
    and the trainer that makes the shipped checkpoints.
  </description>
  <maintainer email="maintainers@seditor-ros.invalid">seditor_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-safetensors</exec_depend>
  <!-- torch, mujoco and gymnasium come from pip (requirements.txt): no rosdep keys. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
