# guidance_node parameters (ros2 run deepc_avoidance guidance_node --ros-args --params-file
# config/guidance.yaml). Units: SI, REP-103 (ENU world frame, yaw CCW from east, radians).
# `/**` applies to the node in any namespace. Every value here is the node's default; ranges are
# enforced by the node (parameter descriptors), cross-parameter rules by its on-set callback.
/**:
  ros__parameters:
    # --- fixed-rate guidance ---------------------------------------------------------------
    rate_hz: 10.0                 # [Hz] guidance rate, 0.1 .. 100
    method: geometric             # geometric | geometric_2005 | dipole (paper §2.1-2.6)
    # --- vehicle and safety zone (§2.1) ----------------------------------------------------
    vehicle_length: 5.8           # [m] L, DeepC: 5.8 m
    safety_factor: 2.0            # [-] n: safety zone = obstacle enlarged by n * L
    cruise_speed: 2.0             # [m/s] v_cruise of eq. (8); also cmd_vel linear.x
    max_turn_rate: 0.1            # [rad/s] saturation of guidance/turn_rate and cmd_vel
    heading_gain: 0.5             # [1/s] heading feedback in guidance/cmd_vel
    goal_tolerance: 5.0           # [m] goal reached within this distance: setpoints stop
    # --- inputs ---------------------------------------------------------------------------
    odom_timeout: 1.0             # [s] odometry older than this (node clock) = no setpoints
    obstacle_memory: 60.0         # [s] lifetime-0 obstacles not refreshed for this long go
    world_frame: map              # world frame id (odometry pose, world-frame inputs)
    base_frame: base_link         # body frame id (odometry child frame, body-frame markers)
    max_markers: 5000             # [-] markers used per MarkerArray; the rest are dropped
    future_stamp_tolerance: 1.0   # [s] stamps further ahead of the node clock are rejected
    velocity_window: 5.0          # [s] short velocity fit window (a 16 s fit too; the better wins)
    max_obstacle_speed: 15.0      # [m/s] faster obstacle velocity fits are rejected (jumps)
    # --- core knobs (GuidanceParams) ------------------------------------------------------
    design_turn_rate: 0.1         # [rad/s] geometric zones get a boundary curvature radius
                                  #   >= cruise_speed / min(design_turn_rate, max_turn_rate)
    ring_width: 5.8               # [m] R_slid - R: ring outside the zone (geometric_2005, eq. 5)
    inner_ring: 11.6              # [m] ring inside the zone, R - w .. R (geometric)
    d_line_max: 10.0              # [m] half width of the switching band between zones (eq. 16)
    side_hysteresis: 5.8          # [m] beyond the symmetry axis before the passing side flips
    polygon_vertices: 16          # [-] circumscribing polygon per zone for merging (eqs. 18-19),
                                  #   a multiple of 4
    # --- outputs --------------------------------------------------------------------------
    markers_rate_hz: 2.0          # [Hz] guidance/markers publication rate (0 = off)
    diagnostics_period: 1.0       # [s] /diagnostics period (also sent on every state change)
    # --- lifecycle ------------------------------------------------------------------------
    autostart: true               # configure + activate at start (false: wait in unconfigured)
    goal_durability: volatile     # goal_pose subscription; transient_local also gets the last
                                  #   goal of a transient_local (latched) publisher at (re)start
    executor: events              # rclpy executor (taken at start): events (C++ dispatch, the
                                  #   CPU floor) or single_threaded
