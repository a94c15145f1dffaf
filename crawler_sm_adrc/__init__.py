"""SPSO-tuned SM-ADRC trajectory tracking for a tracked field robot (ROS 2 Jazzy)."""

__version__ = "0.1.0"
