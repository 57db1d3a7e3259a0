"""deepc_avoidance/sim."""
