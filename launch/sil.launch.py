"""Software in the loop: sim_node + guidance_node + controller_node on sim time.

    ros2 launch crawler_sm_adrc sil.launch.py [path_file:=config/paths/v_path.yaml]
        [namespace:=robot1] [params_file:=/path/params.yaml] [use_sim_time:=true] [record:=run1]

Drives the U path by default (``path_file``, relative: the package share, as the node resolves
it). Every node reads ``params_file`` (its own section and ``/**``); ``use_sim_time`` (default
true) puts every node on the clock that this robot's sim_node publishes, so the run goes as fast
as the lock-step allows (docs/sil.md).

One clock per robot: each node's ``/clock`` is remapped to ``clock`` in its namespace, so with
``namespace:=robot1`` the sim publishes and the nodes follow ``/robot1/clock``, and a second SIL
robot (``namespace:=robot2``, its own ``/robot2/clock``) never mixes time streams with the first
(two sims on one ``/clock`` would step every node back and forth between them). Without a
namespace the clock is the usual ``/clock``.

``record:=<bag>`` also runs crawler_record (on the same clock) into that directory, and sim_node
holds sim time until the recorder has subscribed (``wait_for_recorder``): the bag holds the run
from rest. The run ends by itself: sim_node stops once guidance reports the goal and the robot
is at rest (``end_at_goal``), and the launch then shuts down; the recorder writes what it still
holds and closes the bag. The same programs and YAML as ``crawler_bringup --nodes
sim,guidance,controller [--record <bag>]``.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler
from launch.conditions import IfCondition
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration, NotEqualsSubstitution, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

PACKAGE = "crawler_sm_adrc"
#: The robot's own clock: /clock -> <namespace>/clock for every node of this robot.
CLOCK_REMAP = [("/clock", "clock")]
U_PATH = "config/paths/u_path.csv"


def generate_launch_description():
    params_file = LaunchConfiguration("params_file")
    namespace = LaunchConfiguration("namespace")
    sim_time = {"use_sim_time": ParameterValue(LaunchConfiguration("use_sim_time"), value_type=bool)}
    parameters = [params_file, sim_time]
    recording = NotEqualsSubstitution(LaunchConfiguration("record"), "")
    sim = Node(package=PACKAGE, executable="sim_node", name="sim_node", namespace=namespace,
               parameters=parameters + [{"wait_for_recorder": ParameterValue(recording, value_type=bool)}],
               remappings=CLOCK_REMAP, output="screen")
    return LaunchDescription([
        DeclareLaunchArgument(
            "params_file",
            default_value=PathJoinSubstitution([FindPackageShare(PACKAGE), "config", "params.yaml"]),
            description="ROS parameter YAML read by every node"),
        DeclareLaunchArgument("use_sim_time", default_value="true",
                              description="follow the clock published by this robot's sim_node"),
        DeclareLaunchArgument("namespace", default_value="",
                              description="the robot's namespace (topics, node names and its clock)"),
        DeclareLaunchArgument("path_file", default_value=U_PATH,
                              description="waypoints guidance_node follows (CSV/YAML; relative: the "
                                          "package share); default the paper's U path"),
        DeclareLaunchArgument("record", default_value="",
                              description="bag directory: also run crawler_record into it, the sim "
                                          "held until it records; '' = no recorder"),
        Node(package=PACKAGE, executable="crawler_record", name="crawler_record", namespace=namespace,
             parameters=[sim_time, {"output": LaunchConfiguration("record")}],
             remappings=CLOCK_REMAP, output="screen", condition=IfCondition(recording)),
        sim,
        Node(package=PACKAGE, executable="guidance_node", name="guidance_node", namespace=namespace,
             parameters=parameters + [{"path_file": LaunchConfiguration("path_file")}],
             remappings=CLOCK_REMAP, output="screen"),
        Node(package=PACKAGE, executable="controller_node", name="controller_node", namespace=namespace,
             parameters=parameters, remappings=CLOCK_REMAP, output="screen"),
        # the trial's end (sim_node end_at_goal) ends the launch: the recorder closes its bag
        RegisterEventHandler(OnProcessExit(target_action=sim, on_exit=[
            EmitEvent(event=Shutdown(reason="sim_node ended the run"))])),
    ])
