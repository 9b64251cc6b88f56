# A garage drawn by the seeded generator (sim.random_garage): change layout.random.seed for a new
# one (--set layout.random.seed=7). The robot starts at the first free spot near the south-west
# corner; the transmitter sits near the opposite corner.
name: random_garage
description: A seeded random garage (sim.random_garage), planar base.
seed: 6
layout:
  random: {seed: 0, size_m: [40.0, 30.0]}
radio:
  kind: raytrace
  transmitter: {position_m: [35.0, 25.0, 1.0], tx_power_dbm: 20.0, frequency_hz: 2.4e9}
  shadowing: {enabled: true, sigma_db: 4.0, decorrelation_m: 3.0, seed: 16}
  fading: {kind: gaussian, sigma_db: 1.0}
robot:
  base: planar
mission:
  time_budget_s: 300.0
  goal_radius_m: 2.0
  stop_at_source: false
seeker:
  model: fg
