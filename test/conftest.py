"""Test session set-up. DDS discovery is confined to this machine and to a domain of this
run's own, before anything can import rclpy, so parallel runs never hear each other."""

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 90 + 10))
