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
(:class:`~crawler_sm_adrc.sil.board.LockstepBoard`) -> ``m8_board/motor_input`` ->
sim_node (its ``track_cmd`` remapped there), and back: sim_node's encoder readings
(``joint_states`` remapped to ``m8_board/encoders``) -> feedback frames -> bridge ->
``joint_states`` and ``wheel_odom``. sim_node's own dead reckoning goes to ``sim/wheel_odom``.

Modules: ``config`` (the YAML and a run's choices), ``reference`` (the same trial in the core
alone: :func:`~crawler_sm_adrc.sil.reference.run_core`), ``recorder``, ``board`` (the SIL's M8
board), ``run`` (:func:`~crawler_sm_adrc.sil.run.run_sil`: the nodes of one run). Importing the
package loads no ROS: ``config`` and ``reference`` are pure, the others import rclpy.
"""
