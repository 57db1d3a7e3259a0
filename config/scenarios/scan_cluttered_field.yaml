name: scan_cluttered_field
description: >-
  Raw-scan sonar in heavy clutter (10 false returns per scan, 0.3 m range noise, 5 % lost
  beams): three rocks must be confirmed and the clutter must not.
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 450.0, y: 0.0}
obstacles:
  - {id: 1, x: 120.0, y: 35.0, radius: 10.0}
  - {id: 2, x: 210.0, y: -30.0, radius: 12.0}
  - {id: 3, x: 320.0, y: 25.0, a: 20.0, b: 8.0, yaw: 0.5}
sonar: {range: 150.0, fov_deg: 120.0, rate_hz: 2.0, output: scan, beams: 256,
        range_noise_std: 0.3, beam_dropout: 0.05, clutter_per_scan: 10.0}
max_time: 400.0
expect: {reached: true, collision: false}
