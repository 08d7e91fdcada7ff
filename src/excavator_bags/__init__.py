"""Recording, reading and analysing runs as rosbag2 bags (``metadata.yaml`` + MCAP)."""
