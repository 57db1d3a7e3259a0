"""
Raw sonar returns -> clustered, tracked obstacles (pure Python + numpy/scipy, no rclpy).

The stages, each a small pure function or class that a test can drive with an analytic scan:

1. ``returns``: validate a LaserScan / PointCloud2 (duck-typed, like ``adapters``), gate the
   returns (REP-117, range and intensity limits), interpolate the vehicle pose at each beam's
   time and place the returns in the world frame through the sonar mount.
2. ``clusters``: link returns whose gap is below ``cluster_distance`` plus the spread of the
   beams at their range (range x beam width), drop clusters with too few points.
3. ``shapes``: a circle fitted to an arc, or an ellipse enclosing the points and their point
   reflection (the rule for the unseen back side, see ``shapes``).
4. ``tracks``: gated association (scipy ``linear_sum_assignment``), M-of-N confirmation over
   the scans that covered a track, velocity from ``tracking.fit_velocity`` (the same estimator
   as the guidance's obstacle memory), memory while out of view, stable ids, DELETE on drop.
5. ``pipeline``: ``SonarPerception`` ties them together for the node, the simulator and the
   offline runner (``perceive_offline``).
"""
