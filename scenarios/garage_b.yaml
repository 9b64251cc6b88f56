# The paper's simulation environment, transmitter at location B: at the east end of drive aisle 2,
# in line of sight of most of the garage (the whole aisle and the bays along it). Same layout,
# same start as garage_a.
name: garage_b
description: Paper garage, transmitter at location B (east end of drive aisle 2, in line of sight of most of the garage).
seed: 2
layout_file: layouts/paper_garage.yaml
radio:
  kind: raytrace
  transmitter: {position_m: [46.5, 26.0, 1.0], tx_power_dbm: 20.0, frequency_hz: 2.4e9}
  shadowing: {enabled: true, sigma_db: 4.0, decorrelation_m: 3.0, seed: 12}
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
