"""ROS 2 adapters: one thin rclpy node per process around one stepper (or the emulator's links),
and the tools that need a ROS graph (recorder, player, consoles). Nothing below this package
imports rclpy."""
