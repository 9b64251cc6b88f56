# A tiny room for tests and CI: 12 m x 10 m, one pillar, one short wall, planar base, a short
# budget. Everything a run folder holds can be produced from it in seconds.
name: open_room
description: Tiny 12 x 10 m room with a pillar and a short wall (tests, CI), planar base.
seed: 0
layout:
  name: open_room
  footprint: {size_x_m: 12.0, size_y_m: 10.0, ceiling_height_m: 2.6, ceiling: true}
  outer_walls: {thickness_m: 0.2, material: concrete}
  pillars:
    - {origin_m: [6.0, 5.0], spacing_m: [1.0, 1.0], count: [1, 1], size_m: 0.6}
  walls:
    - {start_m: [8.0, 0.2], end_m: [8.0, 4.0], thickness_m: 0.2}
radio:
  kind: raytrace
  transmitter: {position_m: [10.5, 2.0, 1.0], tx_power_dbm: 0.0, frequency_hz: 2.4e9}
  shadowing: {enabled: true, sigma_db: 3.0, decorrelation_m: 2.0, seed: 10}
  fading: {kind: gaussian, sigma_db: 1.0}
  map_resolution_m: 0.25
robot:
  base: planar
  start: {x_m: 2.0, y_m: 2.0, yaw_rad: 0.0}
mission:
  time_budget_s: 30.0
  goal_radius_m: 1.0
  stop_at_source: false
seeker:
  model: fg
