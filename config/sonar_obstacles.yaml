# sonar_obstacles parameters (ros2 run deepc_avoidance sonar_obstacles --ros-args --params-file
# config/sonar_obstacles.yaml). Units: SI, REP-103 (ENU world frame, yaw CCW, radians).
# `/**` applies to the node in any namespace. Every value here is the node's default; ranges are
# enforced by the node (parameter descriptors), cross-parameter rules by its on-set callback
# (min_range < max_range, confirm_hits <= confirm_window, three distinct frame names).
/**:
  ros__parameters:
    # --- gating of the returns (REP-117: +inf no return, -inf too close, NaN invalid) ------
    min_range: 1.0                # [m] nearer returns are ignored (and the scan's range_min)
    max_range: 200.0              # [m] farther returns are ignored (and the scan's range_max)
    min_intensity: 0.0            # [-] weaker returns are ignored (scans with intensities)
    # --- clustering and shapes -------------------------------------------------------------
    cluster_distance: 2.0         # [m] link distance + 2 x range x beam width
    min_cluster_points: 3         # [-] smaller clusters are dropped (isolated clutter)
    min_obstacle_radius: 0.5      # [m] smallest published semi-axis
    exact_ellipse: false          # true: smallest enclosing ellipse (slow) instead of moments
    # --- tracks ---------------------------------------------------------------------------
    confirm_hits: 3               # [-] M: published after M hits ...
    confirm_window: 5             # [-] N: ... in the last N scans that covered the track
    track_memory: 60.0            # [s] a confirmed track not hit for this long is DELETEd
    max_obstacle_speed: 15.0      # [m/s] association gate of a new track, velocity cap
    # --- frames and the sonar mount (tf2 is not a dependency) ------------------------------
    world_frame: map              # obstacles are published in this frame
    base_frame: base_link         # body frame (x forward, y left)
    sonar_frame: sonar_link       # the scan frame, mounted on base_link at:
    mount_x: 2.5                  # [m] forward
    mount_y: 0.0                  # [m] to port
    mount_yaw: 0.0                # [rad] CCW
    odom_timeout: 1.0             # [s] a beam farther than this from the odometry is not placed
    # --- limits and rates -----------------------------------------------------------------
    max_beams: 20000              # [-] larger LaserScans are rejected (too_many_beams)
    max_points: 100000            # [-] larger PointCloud2s are rejected (too_many_points)
    publish_period: 0.5           # [s] the list is re-sent at least this often without scans
    diagnostics_period: 1.0       # [s]
    autostart: true               # configure + activate at start (false: lifecycle manager)
