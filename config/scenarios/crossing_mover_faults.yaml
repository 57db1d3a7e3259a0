name: crossing_mover_faults
description: >-
  crossing_mover over lossy best-effort links: 30 % of the odometry and sonar messages lost,
  up to 200 ms of jitter, 5 % duplicated and 5 % reordered.
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 400.0, y: 0.0}
obstacles:
  - {id: 1, x: 200.0, y: -100.0, radius: 8.0, vx: 0.0, vy: 1.0}
sonar: {range: 150.0, fov_deg: 120.0, rate_hz: 2.0}
max_time: 320.0
faults:
  odom: {drop: 0.3, jitter: 0.2, duplicate: 0.05, reorder: 0.05}
  sonar: {drop: 0.3, jitter: 0.2, duplicate: 0.05, reorder: 0.05}
expect: {reached: true, collision: false}
