<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>marsdeploy_fsw</name>
  <version>0.2.0</version>
  <description>Client for flight software in its own process under mars-deploy fsil --sequencer-cmd: the scenario, the ready answer, the scenario marks, the lockstep grant and the wait for the sensor samples of each clock, so a user's node is its decision logic alone. Plain rclpy; it needs nothing of marsdeploy.</description>
  <maintainer email="marsdeploy@example.org">marsdeploy</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
