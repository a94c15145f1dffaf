# The topics crawler_record records by default (docs/record_report.md; docs/interfaces.md for types).
#
# name: relative names resolve in the recorder's namespace (a namespace or a remap moves them, as
#       for the nodes); '/diagnostics' and '/parameter_events' are absolute.
# qos:  what the recorder SUBSCRIBES with.
#   reliability: reliable | best_effort | auto. auto: reliable if every publisher offers
#                reliable, else best_effort (what `ros2 bag record` does); with no publisher yet,
#                best_effort, which matches any publisher.
#   durability:  volatile | transient_local | auto. transient_local receives the last message a
#                latched publisher sent before the recorder started (the path); auto: follows
#                the publishers (transient_local only if all of them offer it).
#   depth:       queue length (keep_last): 1000, 10 s of a 100 Hz topic, so a busy CPU delays what
#                the recorder takes (it takes each backlog in one go) instead of losing it; what
#                is lost anyway is counted (sequence gaps) and reported.
# The recorder re-subscribes when the publishers' QoS changes what auto resolves to, or when a
# publisher cannot meet what is asked (reliable asked, a best-effort publisher: best_effort).
# The package's own topics are asked for with the QoS their nodes publish with (reliable,
# docs/nodes.md), so they are subscribed that way at once, before any publisher appears: a run's
# start is recorded from its first message, without a QoS switch when the robot comes up.
# /parameter_events is recorded even when a preset leaves it out.
topics:
  - {name: path, type: nav_msgs/msg/Path,
     qos: {reliability: reliable, durability: transient_local, depth: 1}}
  - {name: odom, type: nav_msgs/msg/Odometry,
     qos: {reliability: reliable, durability: volatile, depth: 1000}}
  - {name: cmd_vel, type: geometry_msgs/msg/TwistStamped,
     qos: {reliability: reliable, durability: volatile, depth: 1000}}
  - {name: track_cmd, type: std_msgs/msg/Float64MultiArray,
     qos: {reliability: reliable, durability: volatile, depth: 1000}}
  # the same commands stamped with the time they were computed (crawler_identify reads them)
  - {name: track_cmd_stamped, type: geometry_msgs/msg/Vector3Stamped,
     qos: {reliability: reliable, durability: volatile, depth: 1000}}
  - {name: joint_states, type: sensor_msgs/msg/JointState,
     qos: {reliability: reliable, durability: volatile, depth: 1000}}
  - {name: wheel_odom, type: nav_msgs/msg/Odometry,
     qos: {reliability: reliable, durability: volatile, depth: 1000}}
  - {name: guidance/tracking_error, type: std_msgs/msg/Float64MultiArray,
     qos: {reliability: reliable, durability: volatile, depth: 1000}}
  - {name: controller/disturbance, type: std_msgs/msg/Float64MultiArray,
     qos: {reliability: reliable, durability: volatile, depth: 1000}}
  # sim_node only: recorded when present.
  - {name: ground_truth, type: nav_msgs/msg/Odometry,
     qos: {reliability: reliable, durability: volatile, depth: 1000}}
  - {name: /diagnostics, type: diagnostic_msgs/msg/DiagnosticArray,
     qos: {reliability: reliable, durability: volatile, depth: 1000}}
  - {name: /parameter_events, type: rcl_interfaces/msg/ParameterEvent,
     qos: {reliability: reliable, durability: volatile, depth: 1000}}
