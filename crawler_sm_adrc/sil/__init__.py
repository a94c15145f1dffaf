"""Software in the loop: sim_node + guidance_node + controller_node over DDS, in one process.

:func:`run_sil` starts the three nodes from one parameter YAML (their sections and ``/**``) plus
a recorder node, on sim time published by sim_node in lock-step with the controller, runs one
path to its end faster than real time, and returns what the nodes PUBLISHED (odom,
ground_truth, cmd_vel, track_cmd, guidance/tracking_error, controller/disturbance,
joint_states) as arrays, with the paper's metrics computed from ground_truth by the core's
:func:`metrics.errors_along_path` and :func:`metrics.tracking_metrics`.

The run ends as core/simulate.py ends one (its :class:`SimConfig`): at the path's end once the
robot has stopped (or ``settle_time`` after the end), when the true lateral error exceeds
``diverge_distance``, or at ``t_max`` of sim time; a wall-clock ``timeout`` bounds it too.
:func:`run_core` runs the same configuration through core/simulate.py alone, for comparison.

Each run gets its own rclpy context and a unique namespace (``/clock`` and ``/diagnostics``
remapped into it), so runs in one process, or other ROS programs in the same domain, never
see each other's topics.

With ``can=True`` the controller's commands reach the plant through CAN instead:
controller_node -> track_cmd -> can_bridge_node -> command frames on a python-can ``virtual``
bus (a channel of its own per run) -> the bridge's lock-step simulated M8 board
(:class:`~crawler_sm_adrc.nodes.lockstep_board.LockstepBoard`) -> ``m8_board/motor_input`` ->
sim_node (its ``track_cmd`` remapped there), and back: sim_node's encoder readings
(``joint_states`` remapped to ``m8_board/encoders``) -> feedback frames -> bridge ->
``joint_states`` and ``wheel_odom``. sim_node's own dead reckoning goes to ``sim/wheel_odom``.

Modules: ``config`` (the YAML and a run's choices), ``reference`` (the same trial in the core
alone), ``recorder``, ``board`` (the SIL's M8 board), ``run`` (the nodes of one run). Importing
the package loads no ROS: the names that need rclpy (``run_sil``, ``run_demo_trial``, ...) load
``run`` on first use.
"""

from crawler_sm_adrc.sil.config import NODE_NAMES, SilConfig, load_config, start_pose
from crawler_sm_adrc.sil.reference import core_scenario, core_trial, run_core

#: Names of ``sil.run`` (rclpy), loaded when first asked for.
_ROS_NAMES = ("CAN_SIM_REMAPS", "Driver", "EXECUTORS", "SilResult", "SilStack", "SilTrial",
              "node_parameters", "prepare_sil", "run_demo_trial", "run_sil")

__all__ = ["NODE_NAMES", "SilConfig", "core_scenario", "core_trial", "load_config", "run_core",
           "start_pose", *_ROS_NAMES]


def __getattr__(name: str):
    if name in _ROS_NAMES:
        from crawler_sm_adrc.sil import run
        return getattr(run, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
