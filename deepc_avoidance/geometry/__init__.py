"""deepc_avoidance/geometry."""
