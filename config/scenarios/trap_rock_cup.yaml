name: trap_rock_cup
description: >-
  Thirteen touching rocks (radius 8 m) on an arc of radius 80 m forming a cup that opens toward the vehicle, the goal behind it.
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 500.0, y: 0.0}
obstacles:
  - {id: 1, x: 328.839, y: -74.621, radius: 8.0}
  - {id: 2, x: 343.111, y: -67.39, radius: 8.0}
  - {id: 3, x: 355.66, y: -57.463, radius: 8.0}
  - {id: 4, x: 365.981, y: -45.238, radius: 8.0}
  - {id: 5, x: 373.664, y: -31.203, radius: 8.0}
  - {id: 6, x: 378.4, y: -15.92, radius: 8.0}
  - {id: 7, x: 380.0, y: 0.0, radius: 8.0}
  - {id: 8, x: 378.4, y: 15.92, radius: 8.0}
  - {id: 9, x: 373.664, y: 31.203, radius: 8.0}
  - {id: 10, x: 365.981, y: 45.238, radius: 8.0}
  - {id: 11, x: 355.66, y: 57.463, radius: 8.0}
  - {id: 12, x: 343.111, y: 67.39, radius: 8.0}
  - {id: 13, x: 328.839, y: 74.621, radius: 8.0}
sonar: {range: 150.0, fov_deg: 120.0, rate_hz: 2.0}
max_time: 900.0
