name: scan_trap_u140
description: >-
  trap_u140 seen by the raw-scan sonar through the sonar_obstacles core. KNOWN DEFECT: the
  long walls get spurious speeds from the perception; dipole and apf leave through a corner
  seam, geometric and geometric_2005 turn back by the mouth (geometric since the tracks are
  stamped with their latest hit and the walls of every opened group are kept,
  geometric_2005 since session 21's track fixes). A dead end: a U of three walls (6 m thick, 140 m deep, 140 m back wall) opening toward the vehicle, the goal beyond its closed end, 3 m gaps at the far corners. The vehicle must turn back out of the mouth and go around.
vehicle: {x: 0.0, y: 0.0, yaw: 0.0, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: 500.0, y: 0.0}
obstacles:
  - {id: 1, x: 270.0, y: 70.0, a: 70.0, b: 3.0, yaw: 0.0}
  - {id: 2, x: 270.0, y: -70.0, a: 70.0, b: 3.0, yaw: 0.0}
  - {id: 3, x: 343.0, y: 0.0, a: 70.0, b: 3.0, yaw: 1.5707963267948966}
sonar: {range: 150.0, fov_deg: 120.0, rate_hz: 2.0, output: scan}
max_time: 900.0
expect: {reached: true, collision: false}
