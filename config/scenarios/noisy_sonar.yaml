name: noisy_sonar
description: Two rocks seen by a poor sonar (1 m position noise, 20 % dropouts, 90 deg view).
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 420.0, y: 0.0}
obstacles:
  - {id: 1, x: 140.0, y: -4.0, radius: 12.0}
  - {id: 2, x: 290.0, y: 10.0, a: 20.0, b: 9.0, yaw: 1.2}
sonar: {range: 120.0, fov_deg: 90.0, rate_hz: 2.0, noise_std: 1.0, dropout: 0.2}
max_time: 340.0
