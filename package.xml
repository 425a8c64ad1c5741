<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>slungload_ros</name>
  <version>0.1.0</version>
  <description>
    Swing-free transport of a cable-suspended load with a quadrotor: motion-capture and MAVLink
    bridges, a dual-rate Kalman filter, LQI / MPC-I / MPC-du controllers (ProxSuite), a mission
    state machine and a simulated vehicle that speaks MAVLink 2 and NatNet.
  </description>
  <maintainer email="dev@slungload.example">slungload_ros developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>ros2launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pymavlink</exec_depend>
  <!-- proxsuite, rosbags and casadi (the trajectory planner and ltv_mpc; its wheel brings
       Ipopt) have no rosdep keys yet; they come from pip (see README). -->

  <test_depend>ament_copyright</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
