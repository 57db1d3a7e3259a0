name: trap_cup_turn_reversed
description: 'Trap Monte Carlo seed 799: a cup of nine rocks seen late (sonar range 71 m) in a cross current.
  The turn back started to the right for the course it had when the cup was half seen; when the cup opened
  and its way out pointed back, the right-hand circle cut the zones of the two upper rocks (collision
  -2.0 m) while the left-hand one was clear. The latched turn is checked again every step and reversed
  (docs/METHOD.md).'
vehicle: {x: 0.0, y: 0.0, yaw: -2.939, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: -367.177, y: -61.989}
obstacles:
- {id: 1, x: -207.916, y: -5.719, radius: 7.53}
- {id: 2, x: -217.579, y: -17.55, radius: 7.53}
- {id: 3, x: -224.106, y: -31.362, radius: 7.53}
- {id: 4, x: -227.11, y: -46.339, radius: 7.53}
- {id: 5, x: -226.415, y: -61.599, radius: 7.53}
- {id: 6, x: -222.062, y: -76.242, radius: 7.53}
- {id: 7, x: -214.307, y: -89.403, radius: 7.53}
- {id: 8, x: -203.608, y: -100.306, radius: 7.53}
- {id: 9, x: -190.596, y: -108.309, radius: 7.53}
sonar: {range: 70.736, fov_deg: 120.0, rate_hz: 2.0}
max_time: 900.0
current: {vx: -0.19, vy: 0.006}
