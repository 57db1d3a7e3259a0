name: scan_mc_38
description: >-
  Monte Carlo seed 38 flown with the raw-scan sonar (issue 17). KNOWN DEFECT for geometric and
  geometric_2005. In the Monte Carlo (sonar noise seed 38) geometric collided
  (-8.0 m) until the perception's clusters were the connected components of their links and a
  view ending at a nearer cluster's shadow was cut; now it flies that seed clear (clearance
  5.9 m). Flown from this file (noise seed 0), dipole and apf fly it clear, but geometric and
  geometric_2005 collide with rock 5 at t = 67.7 s (clearance 0.2 m and 0.1 m). The mover
  passes through rock 2 and the two are tracked as one body whose back-side ellipse grows to
  64 x 21 m along the line of sight at t = 50 s; its zone joins every other zone into one
  common zone around the vehicle, which is opened. The way out asks for a 136 deg left turn
  (course -96 to 40 deg), whose 20 m turning circle at 0.1 rad/s carries the vehicle into rock
  5's zone (inside from t = 60 s); inside two member zones at once the two radial escapes are
  blended half and half (eq. 15 with both distances clamped to 0), and that course leads over
  the top of rock 5. The flight is on a knife edge: that collision is what a CPU with AVX-512
  gives (numpy's AVX-512 kernels); without them (NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL",
  or a CPU without AVX-512) the last-bit differences give a clear flight (6.3 m), so the two
  are non-strict xfails.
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
