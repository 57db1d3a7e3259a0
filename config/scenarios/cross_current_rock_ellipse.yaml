name: cross_current_rock_ellipse
description: >-
  Issue 18 (KNOWN DEFECT): a cross current of 0.5 m/s (a quarter of cruise speed) perpendicular
  to the route sets the vehicle toward a circular rock, passed on its up-current side, and then
  toward an elongated ellipse; flown by its test and `benchmark --vehicle-turn-rate 0.5` so that
  saturation hides nothing. geometric's r peaks at 0.335 rad/s (0.17 at the rock): the course
  is the direction of G and the current carries the track across the tangent into the zone's
  inner ring.
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 700.0, y: 0.0}
current: {vx: 0.0, vy: 0.5}
obstacles:
  - {id: 1, x: 150.0, y: 30.0, radius: 12.0}
  - {id: 2, x: 420.0, y: 45.0, a: 40.0, b: 8.0, yaw: 0.4}
sonar: {range: 150.0, fov_deg: 120.0, rate_hz: 2.0}
max_time: 600.0
