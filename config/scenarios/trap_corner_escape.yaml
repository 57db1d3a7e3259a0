name: trap_corner_escape
description: 'Trap Monte Carlo seed 500: a U of three walls (two 194 m long, a 122 m back wall)
  seen by a 70 m sonar. The vehicle turns inside the opened common zone and ends deep in the corner
  of the back wall and a side wall, inside one wall''s zone and near the other''s. An escape from one
  wall''s zone steered round the other wall''s zone (a member of the same opened common zone, the
  two overlap) led into the corner (collision -2.4 m); members of one opened zone are left alone
  (docs/METHOD.md, measure 6).'
vehicle: {x: 0.0, y: 0.0, yaw: 0.525, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 423.793, y: 229.645}
obstacles:
- {id: 1, x: 215.107, y: 194.982, a: 96.914, b: 2.97, yaw: 0.497}
- {id: 2, x: 276.601, y: 81.5, a: 96.914, b: 2.97, yaw: 0.497}
- {id: 3, x: 333.673, y: 185.829, a: 60.992, b: 2.97, yaw: 2.067}
sonar: {range: 70.33, fov_deg: 120.0, rate_hz: 2.0}
max_time: 900.0
