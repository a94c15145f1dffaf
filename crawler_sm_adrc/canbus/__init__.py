"""CAN link to the TrongLong M8 board, without ROS: DBC + YAML mapping, codec, bridge logic,
bus supervision and a simulated board. ``nodes/can_bridge_node.py`` is a thin rclpy wrapper.

Modules: ``mapping`` (load and check the mapping against the DBC), ``checksum``, ``codec``
(:class:`M8Codec`), ``odometry``, ``bridge`` (:class:`BridgeCore`, :class:`BridgeParams`),
``errorframe``, ``bus`` (open, backoff, listener, capture, supervisor, TX loop), ``sim_board``.
"""
