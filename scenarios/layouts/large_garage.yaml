# A large garage for the scaling study: four 60 m x 40 m bays (each a copy of the paper garage's
# parking module: bay rows, two drive aisles, pillar grid, a stair core) joined through openings
# in the fire walls between them; the west entrance is closed by a wooden gate. Generated once by
# a short script; edit freely.
name: large_garage
footprint:
  size_x_m: 120.0
  size_y_m: 80.0
  ceiling_height_m: 2.6
  ceiling: true
outer_walls:
  thickness_m: 0.3
  material: concrete
  openings:
    west:
    - center_m: 8.55
      width_m: 6.0
pillars:
- origin_m: [4.0, 5.7]
  spacing_m: [7.8, 11.6]
  count: [7, 3]
  size_m: 0.6
  skip: [[6, 1]]
- origin_m: [4.0, 45.7]
  spacing_m: [7.8, 11.6]
  count: [7, 3]
  size_m: 0.6
  skip: [[6, 1]]
- origin_m: [64.0, 5.7]
  spacing_m: [7.8, 11.6]
  count: [7, 3]
  size_m: 0.6
  skip: [[6, 1]]
- origin_m: [64.0, 45.7]
  spacing_m: [7.8, 11.6]
  count: [7, 3]
  size_m: 0.6
  skip: [[6, 1]]
walls:
- start_m: [0.15, 5.55]
  end_m: [0.15, 11.55]
  thickness_m: 0.05
  material: wood
- start_m: [60.0, 0.3]
  end_m: [60.0, 79.7]
  thickness_m: 0.3
  openings:
  - center_m: 8.25
    width_m: 6.0
  - center_m: 25.3
    width_m: 6.0
  - center_m: 51.0
    width_m: 6.0
  - center_m: 66.0
    width_m: 3.0
- start_m: [0.3, 40.0]
  end_m: [59.85, 40.0]
  thickness_m: 0.3
  openings:
  - center_m: 55.0
    width_m: 6.0
  - center_m: 20.0
    width_m: 2.0
- start_m: [60.15, 40.0]
  end_m: [119.7, 40.0]
  thickness_m: 0.3
  openings:
  - center_m: 2.5
    width_m: 4.0
  - center_m: 45.0
    width_m: 2.0
- start_m: [50.0, 16.0]
  end_m: [50.0, 23.0]
  thickness_m: 0.25
  openings:
  - center_m: 3.5
    width_m: 1.2
- start_m: [50.0, 23.0]
  end_m: [56.0, 23.0]
  thickness_m: 0.25
- start_m: [56.0, 23.0]
  end_m: [56.0, 16.0]
  thickness_m: 0.25
- start_m: [56.0, 16.0]
  end_m: [50.0, 16.0]
  thickness_m: 0.25
- start_m: [50.0, 56.0]
  end_m: [50.0, 63.0]
  thickness_m: 0.25
  openings:
  - center_m: 3.5
    width_m: 1.2
- start_m: [50.0, 63.0]
  end_m: [56.0, 63.0]
  thickness_m: 0.25
- start_m: [56.0, 63.0]
  end_m: [56.0, 56.0]
  thickness_m: 0.25
- start_m: [56.0, 56.0]
  end_m: [50.0, 56.0]
  thickness_m: 0.25
- start_m: [110.0, 16.0]
  end_m: [110.0, 23.0]
  thickness_m: 0.25
  openings:
  - center_m: 3.5
    width_m: 1.2
- start_m: [110.0, 23.0]
  end_m: [116.0, 23.0]
  thickness_m: 0.25
- start_m: [116.0, 23.0]
  end_m: [116.0, 16.0]
  thickness_m: 0.25
- start_m: [116.0, 16.0]
  end_m: [110.0, 16.0]
  thickness_m: 0.25
- start_m: [110.0, 56.0]
  end_m: [110.0, 63.0]
  thickness_m: 0.25
  openings:
  - center_m: 3.5
    width_m: 1.2
- start_m: [110.0, 63.0]
  end_m: [116.0, 63.0]
  thickness_m: 0.25
- start_m: [116.0, 63.0]
  end_m: [116.0, 56.0]
  thickness_m: 0.25
- start_m: [116.0, 56.0]
  end_m: [110.0, 56.0]
  thickness_m: 0.25
car_rows:
- start_m: [5.3, 2.8]
  direction_deg: 0.0
  count: 17
  spacing_m: 2.6
  yaw_deg: 90.0
  skip: [0, 7]
- start_m: [5.3, 14.3]
  direction_deg: 0.0
  count: 17
  spacing_m: 2.6
  yaw_deg: 90.0
  skip: [3, 10]
- start_m: [5.3, 19.8]
  direction_deg: 0.0
  count: 17
  spacing_m: 2.6
  yaw_deg: 90.0
  skip: [6, 13]
- start_m: [5.3, 31.3]
  direction_deg: 0.0
  count: 17
  spacing_m: 2.6
  yaw_deg: 90.0
  skip: [9, 16]
- start_m: [5.3, 42.8]
  direction_deg: 0.0
  count: 17
  spacing_m: 2.6
  yaw_deg: 90.0
  skip: [4, 11]
- start_m: [5.3, 54.3]
  direction_deg: 0.0
  count: 17
  spacing_m: 2.6
  yaw_deg: 90.0
  skip: [7, 14]
- start_m: [5.3, 59.8]
  direction_deg: 0.0
  count: 17
  spacing_m: 2.6
  yaw_deg: 90.0
  skip: [0, 10]
- start_m: [5.3, 71.3]
  direction_deg: 0.0
  count: 17
  spacing_m: 2.6
  yaw_deg: 90.0
  skip: [3, 13]
- start_m: [65.3, 2.8]
  direction_deg: 0.0
  count: 17
  spacing_m: 2.6
  yaw_deg: 90.0
  skip: [6, 13]
- start_m: [65.3, 14.3]
  direction_deg: 0.0
  count: 17
  spacing_m: 2.6
  yaw_deg: 90.0
  skip: [9, 16]
- start_m: [65.3, 19.8]
  direction_deg: 0.0
  count: 17
  spacing_m: 2.6
  yaw_deg: 90.0
  skip: [2, 12]
- start_m: [65.3, 31.3]
  direction_deg: 0.0
  count: 17
  spacing_m: 2.6
  yaw_deg: 90.0
  skip: [5, 15]
- start_m: [65.3, 42.8]
  direction_deg: 0.0
  count: 17
  spacing_m: 2.6
  yaw_deg: 90.0
  skip: [0, 10]
- start_m: [65.3, 54.3]
  direction_deg: 0.0
  count: 17
  spacing_m: 2.6
  yaw_deg: 90.0
  skip: [3, 13]
- start_m: [65.3, 59.8]
  direction_deg: 0.0
  count: 17
  spacing_m: 2.6
  yaw_deg: 90.0
  skip: [6, 16]
- start_m: [65.3, 71.3]
  direction_deg: 0.0
  count: 17
  spacing_m: 2.6
  yaw_deg: 90.0
  skip: [2, 9]
