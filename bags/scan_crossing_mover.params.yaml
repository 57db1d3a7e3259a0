# guidance_node parameters of the closed_loop run that recorded this bag.
# scenario: config/scenarios/scan_crossing_mover.yaml
guidance_node:
  ros__parameters:
    method: geometric
    vehicle_length: 5.8
    cruise_speed: 2.0
    max_turn_rate: 0.1
    heading_gain: 0.5
    goal_tolerance: 5.0
