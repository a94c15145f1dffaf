"""Thin rclpy wrappers over the core, one node per module.

``common`` holds what every node shares (parameter declaration and validate-then-apply, diagnostics,
staleness watchdogs, QoS, message checks, ``run_node``). ``gains`` reads and writes gain files
without importing rclpy, so the tuner can use it. Importing this package imports nothing heavy.
"""
