name: trap_shallow
description: >-
  A shallow U (80 m side walls, 160 m back wall) with 8 m gaps at the corners, narrower than the safety zones allow: not a passage.
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 450.0, y: 0.0}
obstacles:
  - {id: 1, x: 240.0, y: 80.0, a: 40.0, b: 3.0, yaw: 0.0}
  - {id: 2, x: 240.0, y: -80.0, a: 40.0, b: 3.0, yaw: 0.0}
  - {id: 3, x: 288.0, y: 0.0, a: 80.0, b: 3.0, yaw: 1.5707963267948966}
sonar: {range: 150.0, fov_deg: 120.0, rate_hz: 2.0}
max_time: 900.0
