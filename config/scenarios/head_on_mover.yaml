name: head_on_mover
description: A small vessel on a reciprocal course (1 m/s westward), closing speed 3 m/s.
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 420.0, y: 0.0}
obstacles:
  - {id: 1, x: 320.0, y: 2.0, radius: 8.0, vx: -1.0, vy: 0.0}
sonar: {range: 150.0, fov_deg: 120.0, rate_hz: 2.0}
max_time: 330.0
