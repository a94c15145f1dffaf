"""On the robot: guidance_node + controller_node + can_bridge_node, on the wall clock.

    ros2 launch crawler_sm_adrc robot.launch.py [params_file:=/path/params.yaml] [use_sim_time:=false]

Localisation (odom) comes from the robot's own stack; the bridge turns track_cmd into CAN frames
for the M8 board. Every node reads ``params_file`` (its own section and ``/**``). The same
programs and YAML as ``crawler_bringup --nodes guidance,controller,can_bridge``.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

PACKAGE = "crawler_sm_adrc"


def generate_launch_description():
    params_file = LaunchConfiguration("params_file")
    parameters = [params_file,
                  {"use_sim_time": ParameterValue(LaunchConfiguration("use_sim_time"), value_type=bool)}]
    return LaunchDescription([
        DeclareLaunchArgument(
            "params_file",
            default_value=PathJoinSubstitution([FindPackageShare(PACKAGE), "config", "params.yaml"]),
            description="ROS parameter YAML read by every node"),
        DeclareLaunchArgument("use_sim_time", default_value="false",
                              description="true only when replaying a bag that publishes /clock"),
        Node(package=PACKAGE, executable="guidance_node", name="guidance_node",
             parameters=parameters, output="screen"),
        Node(package=PACKAGE, executable="controller_node", name="controller_node",
             parameters=parameters, output="screen"),
        Node(package=PACKAGE, executable="can_bridge_node", name="can_bridge_node",
             parameters=parameters, output="screen"),
    ])
