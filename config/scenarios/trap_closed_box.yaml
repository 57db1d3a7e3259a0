name: trap_closed_box
description: >-
  The vehicle starts inside a closed box of four walls (120 m square, ends overlapping): no way out exists, it must report trapped and loiter safely.
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 300.0, y: 0.0}
obstacles:
  - {id: 1, x: 60.0, y: 0.0, a: 65.0, b: 3.0, yaw: 1.5707963267948966}
  - {id: 2, x: -60.0, y: 0.0, a: 65.0, b: 3.0, yaw: 1.5707963267948966}
  - {id: 3, x: 0.0, y: 60.0, a: 65.0, b: 3.0, yaw: 0.0}
  - {id: 4, x: 0.0, y: -60.0, a: 65.0, b: 3.0, yaw: 0.0}
sonar: {range: 150.0, fov_deg: 120.0, rate_hz: 2.0}
max_time: 400.0
expect: {reached: false, collision: false}
