# The paper's robot run: the robot starts at one end of a parking area; the radio is at the end
# of a hallway after two left-hand turns (east along the parking, north up the hallway at the
# east end, west along the upper hallway to its far end). A storage room with one door off the
# parking is the open passage to explore. Factor graph with k_g = 100 (the robot profile).
name: garage_corridor
description: Transmitter at the end of a hallway after two left turns (the paper's robot run).
seed: 3
layout_file: layouts/corridor.yaml
radio:
  kind: raytrace
  transmitter: {position_m: [2.0, 24.5, 1.0], tx_power_dbm: 20.0, frequency_hz: 2.4e9}
  shadowing: {enabled: true, sigma_db: 4.0, decorrelation_m: 3.0, seed: 13}
  fading: {kind: gaussian, sigma_db: 1.0}
robot:
  base: legged
  start: {x_m: 3.0, y_m: 8.5, yaw_rad: 0.0}
mission:
  time_budget_s: 400.0
  goal_radius_m: 2.0
  stop_at_source: false
seeker:
  model: fg
