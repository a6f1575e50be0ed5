<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rulelang</name>
  <version>0.1.0</version>
  <description>The rulelang executive on ROS 2: the dispatcher (rulelang-dispatcher), the simulated car (rulelang-simcar), the SUMO bridge (rulelang-sumo-bridge) and the rule tools (rulelang), built from the Python packages at the repository root.</description>
  <maintainer email="rulelang@users.noreply.github.com">rulelang maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rulelang_msgs</exec_depend>
  <!-- The Python libraries (lark, lxml, networkx, jinja2, pyyaml, rosbags, mcap, matplotlib,
       graphviz-pure) come from pip: `pip install .` at the repository root (docs/ros2.md). -->
  <exec_depend>python3-lxml</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-networkx</exec_depend>
  <exec_depend>python3-jinja2</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
