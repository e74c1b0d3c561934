"""How a checkpoint or a shield is measured, apart from how it is trained: episodes
and metrics, actors, screening, the rule-shield sweep, video, plots. No rclpy."""
