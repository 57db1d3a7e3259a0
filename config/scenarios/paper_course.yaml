name: paper_course
description: >
  Paper Fig. 11-like course: five rocks (circles and ellipses) between start and goal, cruise
  speed 2 m/s (DeepC, L = 5.8 m, max turn rate 0.1 rad/s).
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 780.0, y: 0.0}
obstacles:
  - {id: 1, x: 120.0, y: 8.0, radius: 14.0}
  - {id: 2, x: 260.0, y: -25.0, a: 35.0, b: 12.0, yaw: 0.5}
  - {id: 3, x: 380.0, y: 40.0, radius: 18.0}
  - {id: 4, x: 520.0, y: -10.0, a: 28.0, b: 14.0, yaw: -0.4}
  - {id: 5, x: 650.0, y: 35.0, radius: 12.0}
sonar: {range: 150.0, fov_deg: 120.0, rate_hz: 2.0, noise_std: 0.0, dropout: 0.0}
max_time: 600.0
