name: scan_scanning_sonar
description: >-
  Mechanically scanning sonar: one beam sweeps the 120 deg sector in 4 s (180 beams per
  sweep), published 4 times a second with time_increment set; a rock ahead and a slow mover.
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 420.0, y: 0.0}
obstacles:
  - {id: 1, x: 150.0, y: 12.0, radius: 12.0}
  - {id: 2, x: 260.0, y: -70.0, radius: 6.0, vx: 0.0, vy: 0.8}
sonar: {range: 150.0, fov_deg: 120.0, rate_hz: 4.0, output: scan, beams: 180,
        range_noise_std: 0.2, beam_dropout: 0.02, clutter_per_scan: 2.0, mode: scanning,
        sweep_period_s: 4.0}
max_time: 400.0
expect: {reached: true, collision: false}
