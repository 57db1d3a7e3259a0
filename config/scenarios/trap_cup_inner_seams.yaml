name: trap_cup_inner_seams
description: 'Trap Monte Carlo seed 789: a cup of eleven rocks in a light current, entered at 0.1 rad/s. The turn
  back was latched left, then reversed to the right (the left-hand circle came to cut the upper rocks), which carried
  the vehicle deeper into the cup; the exit point of the common zone then led along the concave inner side of the
  cup, from seam to seam (collision -4.6 m). The way chosen is checked again every 10 m from where the vehicle is,
  with its latched turn: the cup is left by the free-water route, back out of the mouth (docs/METHOD.md).'
vehicle: {x: 0.0, y: 0.0, yaw: 0.011, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 403.894, y: -3.899}
obstacles:
- {id: 1, x: 198.722, y: -73.686, radius: 7.478}
- {id: 2, x: 212.641, y: -64.96, radius: 7.478}
- {id: 3, x: 224.291, y: -53.378, radius: 7.478}
- {id: 4, x: 233.098, y: -39.511, radius: 7.478}
- {id: 5, x: 238.629, y: -24.042, radius: 7.478}
- {id: 6, x: 240.61, y: -7.735, radius: 7.478}
- {id: 7, x: 238.944, y: 8.608, radius: 7.478}
- {id: 8, x: 233.713, y: 24.181, radius: 7.478}
- {id: 9, x: 225.175, y: 38.215, radius: 7.478}
- {id: 10, x: 213.75, y: 50.02, radius: 7.478}
- {id: 11, x: 200.003, y: 59.013, radius: 7.478}
sonar: {range: 79.732, fov_deg: 120.0, rate_hz: 2.0}
max_time: 900.0
current: {vx: 0.074, vy: 0.151}
