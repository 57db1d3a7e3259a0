name: scan_crossing_mover
description: >-
  Raw-scan sonar. A vessel crossing from the right at 1 m/s on a collision course (as
  crossing_mover); its track and velocity come from the sonar_obstacles core.
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 400.0, y: 0.0}
obstacles:
  - {id: 1, x: 200.0, y: -100.0, radius: 8.0, vx: 0.0, vy: 1.0}
sonar: {range: 150.0, fov_deg: 120.0, rate_hz: 2.0, output: scan, beams: 256,
        range_noise_std: 0.2, beam_dropout: 0.02, clutter_per_scan: 2.0}
max_time: 320.0
expect: {reached: true, collision: false}
