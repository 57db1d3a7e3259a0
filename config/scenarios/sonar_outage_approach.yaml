name: sonar_outage_approach
description: >-
  single_circle with the sonar silent for 20 s on the approach (45 .. 65 s, from about 70 m to
  40 m off the rock): the guidance flies on its obstacle memory.
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 320.0, y: 0.0}
obstacles:
  - {id: 1, x: 160.0, y: 3.0, radius: 15.0}
sonar: {range: 150.0, fov_deg: 120.0, rate_hz: 2.0, noise_std: 0.0, dropout: 0.0}
max_time: 260.0
faults:
  sonar_outages: [{start: 45.0, duration: 20.0}]
expect: {reached: true, collision: false}
