name: narrow_passage
description: >
  Two rocks 60 m apart, the gap off the straight line: their safety zones (radius 23.6 m) leave
  a 12.8 m wide passage from y = 3.6 m to y = 16.4 m, and the straight line to the goal grazes
  the southern zone; the vehicle has to pick the passage (or go round).
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 400.0, y: 0.0}
obstacles:
  - {id: 1, x: 200.0, y: 38.0, radius: 12.0}
  - {id: 2, x: 200.0, y: -22.0, radius: 12.0}
sonar: {range: 150.0, fov_deg: 120.0, rate_hz: 2.0}
max_time: 320.0
