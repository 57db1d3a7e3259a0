name: trap_u200
description: >-
  A deeper dead end: 200 m side walls, 180 m back wall, 3 m corner gaps; the back wall comes into sonar range only once the vehicle is inside the U.
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 560.0, y: 0.0}
obstacles:
  - {id: 1, x: 300.0, y: 90.0, a: 100.0, b: 3.0, yaw: 0.0}
  - {id: 2, x: 300.0, y: -90.0, a: 100.0, b: 3.0, yaw: 0.0}
  - {id: 3, x: 403.0, y: 0.0, a: 90.0, b: 3.0, yaw: 1.5707963267948966}
sonar: {range: 150.0, fov_deg: 120.0, rate_hz: 2.0}
max_time: 900.0
