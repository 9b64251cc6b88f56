# The paper's robot run: the robot starts at one end of a parking area; the transmitter is at the
# end of a hallway after two left turns (east along the parking, left = north up a hallway at the
# east end, left = west along a hallway to its far end). The block between the parking and the
# westward hallway is a storage room with one door from the parking (an open passage to explore).
name: corridor_garage
footprint: {size_x_m: 37.3, size_y_m: 26.3, ceiling_height_m: 2.6, ceiling: true}
outer_walls: {thickness_m: 0.3, material: concrete}
pillars:
  - {origin_m: [4.0, 5.6], spacing_m: [7.8, 7.8], count: [4, 1], size_m: 0.6}
walls:
  # Storage block (x 0.3-34, y 12-23), door from the parking.
  - start_m: [0.3, 12.0]
    end_m: [34.0, 12.0]
    thickness_m: 0.25
    openings: [{center_m: 14.0, width_m: 1.5}]
  - {start_m: [34.0, 12.0], end_m: [34.0, 23.0], thickness_m: 0.25}
  - {start_m: [34.0, 23.0], end_m: [0.3, 23.0], thickness_m: 0.25}
car_rows:
  - {start_m: [5.3, 2.8], direction_deg: 0.0, count: 10, spacing_m: 2.6, yaw_deg: 90.0, skip: [4]}
  - {start_m: [8.0, 9.8], direction_deg: 0.0, count: 4, spacing_m: 5.2, yaw_deg: 0.0}
