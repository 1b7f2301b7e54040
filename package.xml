<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>antislip_ros</name>
  <version>0.1.0</version>
  <description>
    Hardware-in-the-loop simulation of railway wheel-slide protection (anti-slip device) during
    braking of a four-axle disc-braked coach: a numpy physics and control core, ROS 2 nodes for the
    plant, track tribology, axle controllers and distributor valve, MCAP recording and the
    antislip command line.
  </description>
  <maintainer email="maintainers@antislip-ros.example.org">antislip_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>ros2launch</exec_depend>  <!-- ros2 launch of launch/antislip.launch.py -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>  <!-- the core's compiled kernels -->
  <exec_depend>python3-yaml</exec_depend>
  <!-- The MCAP writer (PyPI package "mcap") has no rosdep key; setup.py lists it in install_requires. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
