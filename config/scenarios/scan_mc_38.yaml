name: scan_mc_38
description: >-
  Monte Carlo seed 38 flown with the raw-scan sonar (issue 17). It collided with every method
  but the dipole (geometric -8.0 m in the Monte Carlo with sonar noise seed 38; -1.7 m from this
  file, noise seed 0): a rock half hidden behind a nearer one was joined to it through a
  clutter return beside the occluding edge (clusters were runs of beam order), and its
  shadow-cut arc was given a 64 m ellipse; that zone led the vehicle into a third rock. Fixed
  in the perception (clusters are the connected components of the links; a view ending at a
  nearer cluster's shadow is cut): now a regression scenario for every method.
vehicle: {x: 0.0, y: 0.0, yaw: -1.44, length: 5.8, cruise_speed: 2.0, max_turn_rate: 0.1}
goal: {x: -0.742, y: -447.152}
obstacles:
- {id: 1, x: -51.462, y: -218.448, radius: 11.01, vx: 0.331, vy: 0.604}
- {id: 2, x: -39.794, y: -192.904, radius: 12.395}
- {id: 3, x: -51.725, y: -123.407, radius: 13.988}
- {id: 4, x: 38.716, y: -152.511, radius: 15.049}
- {id: 5, x: 8.364, y: -135.096, radius: 8.771}
sonar: {range: 150.0, fov_deg: 120.0, rate_hz: 2.0, noise_std: 0.0, dropout: 0.1, output: scan}
max_time: 600.0
