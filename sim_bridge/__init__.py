"""The MuJoCo Safety-Gym world (sim_bridge.world) and its ROS bridge node."""
