"""The package's QoS profiles, one per kind of topic (docs/nodes.md explains each choice)."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: ``path``: reliable + transient_local, depth 1 ("latched"): a node started after the planner
#: still gets the last path; only the newest path matters.
PATH_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Subscribing to ``odom``: best effort matches both best-effort (sensor-data) and reliable
#: publishers; a late pose is worth less than the next one, so nothing is retransmitted.
ODOM_SUB_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5,
                          reliability=ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.VOLATILE)
#: Publishing state (``odom``, ``wheel_odom``, ``joint_states``, ``ground_truth``): reliable
#: matches every subscriber (rviz, ros2 bag, best-effort controllers alike).
STATE_PUB_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)
#: Commands (``cmd_vel``, ``track_cmd``): reliable, keep only the newest (depth 1): a queued old
#: command is never better than the current one.
COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
#: Monitoring outputs (tracking error, disturbance estimates): reliable, small queue so a
#: recorder sees every sample.
MONITOR_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
