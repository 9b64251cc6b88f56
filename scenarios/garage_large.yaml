# The scaling study: four 60 m x 40 m bays (120 m x 80 m), transmitter in the far (north-east)
# bay. A 2400 s budget at a 10 Hz SNR rate gives 24,000 measurements in one mission, enough to
# show how inference time grows with the number of measurements. Planar base (the walker adds
# nothing to a scaling study and costs most of the simulation time).
name: garage_large
description: Four-bay 120 x 80 m garage, 2400 s budget (>= 20,000 SNR measurements at 10 Hz) for the scaling study.
seed: 5
layout_file: layouts/large_garage.yaml
radio:
  kind: raytrace
  transmitter: {position_m: [112.0, 72.0, 1.0], tx_power_dbm: 20.0, frequency_hz: 2.4e9}
  shadowing: {enabled: true, sigma_db: 4.0, decorrelation_m: 3.0, seed: 15}
  fading: {kind: gaussian, sigma_db: 1.0}
  map_resolution_m: 0.5
robot:
  base: planar
  start: {x_m: 6.0, y_m: 8.5, yaw_rad: 0.0}
mission:
  time_budget_s: 2400.0
  goal_radius_m: 2.0
  stop_at_source: false
seeker:
  model: fg
