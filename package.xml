<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>muppet3d_ros</name>
  <version>0.1.0</version>
  <description>Online 3D pose and identity tracking of animal groups from several calibrated cameras (3D-MuPPET as a ROS 2 node graph): pose, tracker and fusion nodes, bag player and recorder, simulator, evaluation.</description>
  <maintainer email="muppet3d@example.org">muppet3d_ros maintainers</maintainer>
  <license>MIT</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>ament_cmake_python</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <!-- The interfaces in msg/ (muppet3d_ros/msg/...) use these. -->
  <depend>builtin_interfaces</depend>
  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- Compiles the triangulation's per-point refinement (muppet3d_ros/core/jit.py);
       without it that loop runs interpreted, the same results more slowly. -->
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-pandas</exec_depend>
  <exec_depend>rviz2</exec_depend>
  <!-- Ubuntu 24.04's apt torch and torchvision, built against its numpy 1.26. -->
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-torchvision</exec_depend>
  <exec_depend>python3-filterpy-pip</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- Importing SLEAP analysis files and Anipose's points3d.h5; PyTables for
       DeepLabCut's .h5 through pandas. -->
  <exec_depend>python3-h5py</exec_depend>
  <exec_depend>python3-tables</exec_depend>
  <!-- motmetrics, trackeval and aniposelib (evaluation only), and sleap-io, pynwb
       and ndx-pose (muppet3d import / export) have no rosdep key:
       pip install -r requirements.txt -c constraints.txt installs them (README). -->

  <test_depend>ament_cmake_pytest</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>mcap-ros2-support</test_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
