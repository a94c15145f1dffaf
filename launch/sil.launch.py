"""Software in the loop: sim_node + guidance_node + controller_node on sim time.

    ros2 launch crawler_sm_adrc sil.launch.py [params_file:=/path/params.yaml] [use_sim_time:=true]

Every node reads ``params_file`` (its own section and ``/**``); ``use_sim_time`` (default true)
puts every node on the ``/clock`` that sim_node publishes, so the run goes as fast as the
lock-step allows (docs/sil.md). The same programs and YAML as ``crawler_bringup --nodes
sim,guidance,controller``.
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
        DeclareLaunchArgument("use_sim_time", default_value="true",
                              description="follow the /clock published by sim_node"),
        Node(package=PACKAGE, executable="sim_node", name="sim_node",
             parameters=parameters, output="screen"),
        Node(package=PACKAGE, executable="guidance_node", name="guidance_node",
             parameters=parameters, output="screen"),
        Node(package=PACKAGE, executable="controller_node", name="controller_node",
             parameters=parameters, output="screen"),
    ])
