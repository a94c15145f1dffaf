<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>crawler_sm_adrc</name>
  <version>0.1.0</version>
  <description>
    SPSO-tuned sliding-mode ADRC (SM-ADRC) trajectory tracking for a tracked field robot:
    guidance, velocity controller, simulator and CAN bridge nodes over a ROS-free numpy core.
  </description>
  <!-- No real address exists for this project yet; the reserved .invalid TLD (RFC 2606) never
       routes, so nothing is sent to a stranger's domain. Replace it when the project has one. -->
  <maintainer email="maintainers@crawler-sm-adrc.invalid">crawler_sm_adrc maintainers</maintainer>
  <license>MIT</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- crawler_identify only (scipy.optimize.least_squares) -->
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-can</exec_depend>
  <!-- rosdistro has no apt key for cantools, only the pip key python3-cantools-pip
       (rosdep/python.yaml): `rosdep install` then runs `pip install cantools`. -->
  <exec_depend>python3-cantools-pip</exec_depend>
  <!-- The offline tools (setup.py's `tools` extra): figures, progress bars, bags. A colcon
       install gets them through rosdep; where one is missing the tool says so in one line. -->
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- rosbags and mcap have no apt key, only pip keys (rosdep/python.yaml); mcap alone has
       none: mcap-ros2-support's pip install brings it. ruamel.yaml: bagio reads metadata.yaml. -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <exec_depend>python3-ruamel.yaml</exec_depend>
  <!-- the cluster option of crawler_tune and crawler_compare (setup.py: the cluster extra): Dask distributed -->
  <exec_depend>python3-distributed</exec_depend>
  <!-- setup.py's `fast` extra: the tuner's swarm controller compiled (core/compiled.py). The
       nodes never import it; where it is missing the tuner runs the same equations on numpy. -->
  <exec_depend>python3-numba</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
