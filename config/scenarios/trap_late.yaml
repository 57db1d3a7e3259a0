name: trap_late
description: >-
  The 200 m deep U of trap_u200 seen by a short-range sonar (70 m): the dead end comes into view only deep inside the channel.
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 560.0, y: 0.0}
obstacles:
  - {id: 1, x: 300.0, y: 90.0, a: 100.0, b: 3.0, yaw: 0.0}
  - {id: 2, x: 300.0, y: -90.0, a: 100.0, b: 3.0, yaw: 0.0}
  - {id: 3, x: 403.0, y: 0.0, a: 90.0, b: 3.0, yaw: 1.5707963267948966}
sonar: {range: 70.0, fov_deg: 120.0, rate_hz: 2.0}
max_time: 900.0
