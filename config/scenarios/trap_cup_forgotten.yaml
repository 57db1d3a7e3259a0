name: trap_cup_forgotten
description: 'Trap Monte Carlo seed 31: a cup of eight rocks left by its exit point; out of the forward
  sonar view its rocks were forgotten one by one while the vehicle went round it, the shrinking common
  zone led back toward the cup and the vehicle ended inside a re-formed common zone near a rock (collision
  -1.9 m). The static walls of every opened common zone are now kept while inside and as a dead end after
  leaving it away from the goal (docs/METHOD.md).'
vehicle: {x: 0.0, y: 0.0, yaw: 2.824, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: -342.618, y: 81.322}
obstacles:
- {id: 1, x: -163.407, y: 136.019, radius: 11.976}
- {id: 2, x: -189.327, y: 131.658, radius: 11.976}
- {id: 3, x: -211.637, y: 117.762, radius: 11.976}
- {id: 4, x: -226.982, y: 96.422, radius: 11.976}
- {id: 5, x: -233.052, y: 70.848, radius: 11.976}
- {id: 6, x: -228.934, y: 44.888, radius: 11.976}
- {id: 7, x: -215.248, y: 22.448, radius: 11.976}
- {id: 8, x: -194.053, y: 6.904, radius: 11.976}
sonar: {range: 70.548, fov_deg: 120.0, rate_hz: 2.0}
max_time: 900.0
