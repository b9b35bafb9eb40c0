"""ROS 2 interop without ROS: the rmw_zenoh bridge (``tdacm run ros2``) and the conversion it
shares with ``tdacm log export --format rosbag2`` (docs/ros2.md)."""
