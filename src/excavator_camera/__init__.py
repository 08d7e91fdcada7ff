"""The machine's camera: the scene it sees, its renderers and its JPEG frames (no ROS)."""
