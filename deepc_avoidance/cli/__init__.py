"""deepc_avoidance/cli."""
