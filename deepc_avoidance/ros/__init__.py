"""deepc_avoidance/ros."""
