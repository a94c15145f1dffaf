"""The paper's method as a pure numpy core: no rclpy import anywhere below this package."""
