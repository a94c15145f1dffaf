"""Thin rclpy wrappers over the core, one node per module.

What every node shares, one concern a module: ``parameters`` (ROS parameters declared from the
core's dataclasses, validate-then-apply), ``set_services`` (a set request checked whole),
``command_line`` (where start values came from), ``usage`` (``--help``), ``base`` (``CrawlerNode``, ``run_node``, spin and
shutdown), ``qos``, ``diagnostics`` (status, staleness watchdogs, reject counter). The names of
the ROS interface are in ``crawler_sm_adrc.interfaces``. Importing this package imports nothing
heavy.
"""
