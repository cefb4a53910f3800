"""The graph's services by name: what `handmap <service>` runs as `python -m services.<name>`, and what a compose
service's command must start with."""

SERVICES = {
    "router": "run the Zenoh router of a session (listens on tcp/127.0.0.1:7447 by default)",
    "source": "play a primary-hand motion (glove emulator) or keypoints on ph/joints",
    "mapper": "map primary-hand frames to one target hand's joint commands",
    "sim": "simulate one target hand in PyBullet, driven by its joint commands",
    "recorder": "record every stream of a session to an MCAP file",
    "metrics": "the session's figures and its Rerun views (metrics logger)",
    "ros2": "publish the session's joint commands, PH joints, TF and URDFs on ROS 2 (one rclpy node)",
}
