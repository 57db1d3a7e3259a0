name: trap_narrow_channel
description: 'Trap Monte Carlo seed 477: a U of two 214 m walls 106 m apart and a 101 m back wall, entered at 0.1
  rad/s. The zones of thin walls are wide (b = 48.7 m for a 3.8 m wall), so the free water of the channel is 10
  m wide: on the 4 m grid of the way out it was not connected to the mouth and the vehicle was reported trapped
  and loitered for 1700 s. Before calling it trapped the way out is looked for again on a 2 m grid; the vehicle
  leaves by the mouth and goes round (docs/METHOD.md).'
vehicle: {x: 0.0, y: 0.0, yaw: 0.546, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 469.22, y: 360.655}
obstacles:
- {id: 1, x: 222.275, y: 245.692, a: 107.085, b: 3.774, yaw: 0.655}
- {id: 2, x: 287.149, y: 161.29, a: 107.085, b: 3.774, yaw: 0.655}
- {id: 3, x: 342.607, y: 271.05, a: 50.725, b: 3.774, yaw: 2.226}
sonar: {range: 88.269, fov_deg: 120.0, rate_hz: 2.0}
max_time: 900.0
