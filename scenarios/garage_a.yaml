# The paper's simulation environment, transmitter at location A: inside the storage room in the
# north-east corner, whose only door faces west, so strong readings are only seen in direct line
# of sight through the door. The robot starts in drive aisle 1 near the west entrance.
name: garage_a
description: Paper garage, transmitter at location A (storage room, line of sight only through its door).
seed: 1
layout_file: layouts/paper_garage.yaml
radio:
  kind: raytrace
  transmitter: {position_m: [57.0, 36.5, 1.0], tx_power_dbm: 20.0, frequency_hz: 2.4e9}
  shadowing: {enabled: true, sigma_db: 4.0, decorrelation_m: 3.0, seed: 11}
  fading: {kind: gaussian, sigma_db: 1.0}
robot:
  base: legged
  start: {x_m: 6.0, y_m: 8.5, yaw_rad: 0.0}
mission:
  time_budget_s: 600.0
  goal_radius_m: 2.0
  stop_at_source: false
seeker:
  model: fg
