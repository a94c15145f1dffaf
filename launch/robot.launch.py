"""On the robot: guidance_node + controller_node + can_bridge_node, on the wall clock.

    ros2 launch crawler_sm_adrc robot.launch.py [path_file:=config/paths/u_path.csv]
        [namespace:=robot1] [params_file:=/path/params.yaml] [use_sim_time:=false] [record:=run1]

Localisation (odom) comes from the robot's own stack; the bridge turns track_cmd into CAN frames
for the M8 board. Every node reads ``params_file`` (its own section and ``/**``). ``path_file``
(default: none, the path comes on the ``path`` topic) is the waypoint file guidance_node loads
at start. ``namespace`` puts the robot's topics and nodes under it. On the wall clock there is
no /clock; ``use_sim_time:=true`` (replaying a bag that publishes /clock) follows the global
/clock, the one ``ros2 bag play --clock`` publishes. ``record:=<bag>`` also runs crawler_record
into that directory, started before the other nodes (its subscriptions exist when theirs
publish); Ctrl-C ends it with the rest, after it wrote what it still held. The same programs and
YAML as ``crawler_bringup --nodes guidance,controller,can_bridge [--record <bag>]``.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, NotEqualsSubstitution, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

PACKAGE = "crawler_sm_adrc"


def generate_launch_description():
    params_file = LaunchConfiguration("params_file")
    namespace = LaunchConfiguration("namespace")
    sim_time = {"use_sim_time": ParameterValue(LaunchConfiguration("use_sim_time"), value_type=bool)}
    parameters = [params_file, sim_time]
    return LaunchDescription([
        DeclareLaunchArgument(
            "params_file",
            default_value=PathJoinSubstitution([FindPackageShare(PACKAGE), "config", "params.yaml"]),
            description="ROS parameter YAML read by every node"),
        DeclareLaunchArgument("use_sim_time", default_value="false",
                              description="true only when replaying a bag that publishes /clock"),
        DeclareLaunchArgument("namespace", default_value="",
                              description="the robot's namespace (topics and node names)"),
        DeclareLaunchArgument("path_file", default_value="",
                              description="waypoints guidance_node loads at start (CSV/YAML; relative: "
                                          "the package share); empty: wait for the path topic"),
        DeclareLaunchArgument("record", default_value="",
                              description="bag directory: also run crawler_record into it; '' = "
                                          "no recorder"),
        Node(package=PACKAGE, executable="crawler_record", name="crawler_record", namespace=namespace,
             parameters=[sim_time, {"output": LaunchConfiguration("record")}], output="screen",
             condition=IfCondition(NotEqualsSubstitution(LaunchConfiguration("record"), ""))),
        Node(package=PACKAGE, executable="guidance_node", name="guidance_node", namespace=namespace,
             parameters=parameters + [{"path_file": LaunchConfiguration("path_file")}], output="screen"),
        Node(package=PACKAGE, executable="controller_node", name="controller_node", namespace=namespace,
             parameters=parameters, output="screen"),
        Node(package=PACKAGE, executable="can_bridge_node", name="can_bridge_node", namespace=namespace,
             parameters=parameters, output="screen"),
    ])
