name: scan_rock_edge_on
description: >-
  Raw-scan sonar. A long thin rock (80 m x 8 m) lies along the track just beside it, so the
  sonar first sees only its narrow end; its length shows as the vehicle comes abeam.
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 450.0, y: 0.0}
obstacles:
  - {id: 1, x: 220.0, y: 14.0, a: 40.0, b: 4.0, yaw: 0.0}
sonar: {range: 150.0, fov_deg: 120.0, rate_hz: 2.0, output: scan, beams: 128,
        range_noise_std: 0.2, beam_dropout: 0.02, clutter_per_scan: 2.0, mode: sector,
        mount: {x: 2.5, y: 0.0, yaw: 0.0}}
max_time: 400.0
expect: {reached: true, collision: false}
