# The paper's extended field trial: the transmitter is outside the garage, in an open-air strip
# north of it. Three corridors lead north from the parking; the first two are dead ends, only the
# third opens outside (the robot has to discover which). No ceiling slab over the footprint.
name: garage_outside
description: Transmitter outside the garage; only the third of three corridors leads out (extended field trial).
seed: 4
layout_file: layouts/outside.yaml
radio:
  kind: raytrace
  transmitter: {position_m: [34.0, 45.0, 1.0], tx_power_dbm: 20.0, frequency_hz: 2.4e9}
  shadowing: {enabled: true, sigma_db: 4.0, decorrelation_m: 3.0, seed: 14}
  fading: {kind: gaussian, sigma_db: 1.0}
robot:
  base: legged
  start: {x_m: 3.0, y_m: 8.5, yaw_rad: 0.0}
mission:
  time_budget_s: 900.0
  goal_radius_m: 2.0
  stop_at_source: false
seeker:
  model: fg
