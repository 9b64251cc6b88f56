# The paper's extended field trial: the transmitter is outside the garage. The footprint is the
# garage (y < 36 m) plus an open-air strip north of it (y 36-52 m, no ceiling). The garage's
# north side is built of interior walls: three corridors lead north from the parking; the first
# two are dead ends, only the third opens onto the outdoor strip.
name: outside_garage
footprint: {size_x_m: 60.0, size_y_m: 52.0, ceiling_height_m: 2.6, ceiling: false}
outer_walls: {thickness_m: 0.3, material: concrete}
pillars:
  - {origin_m: [4.0, 5.6], spacing_m: [7.8, 9.3], count: [8, 2], size_m: 0.6}
walls:
  # Parking / corridor block boundary with the three corridor entrances (x 8-12, 24-28, 40-44).
  - start_m: [0.3, 20.0]
    end_m: [59.7, 20.0]
    thickness_m: 0.25
    openings: [{center_m: 9.7, width_m: 4.0}, {center_m: 25.7, width_m: 4.0}, {center_m: 41.7, width_m: 4.0}]
  # Corridor side walls.
  - {start_m: [8.0, 20.0], end_m: [8.0, 36.0], thickness_m: 0.25}
  - {start_m: [12.0, 20.0], end_m: [12.0, 36.0], thickness_m: 0.25}
  - {start_m: [24.0, 20.0], end_m: [24.0, 36.0], thickness_m: 0.25}
  - {start_m: [28.0, 20.0], end_m: [28.0, 36.0], thickness_m: 0.25}
  - {start_m: [40.0, 20.0], end_m: [40.0, 36.0], thickness_m: 0.25}
  - {start_m: [44.0, 20.0], end_m: [44.0, 36.0], thickness_m: 0.25}
  # The garage's north facade: only the third corridor opens outside.
  - start_m: [0.3, 36.0]
    end_m: [59.7, 36.0]
    thickness_m: 0.3
    openings: [{center_m: 41.7, width_m: 3.5}]
car_rows:
  - {start_m: [5.3, 2.8], direction_deg: 0.0, count: 21, spacing_m: 2.6, yaw_deg: 90.0, skip: [6, 15]}
  # North bay row of the parking, cleared in front of the corridor entrances.
  - {start_m: [5.3, 17.4], direction_deg: 0.0, count: 21, spacing_m: 2.6, yaw_deg: 90.0, skip: [1, 2, 3, 7, 8, 9, 13, 14, 15]}
  # Cars parked in the open-air lot.
  - {start_m: [6.0, 48.5], direction_deg: 0.0, count: 8, spacing_m: 2.6, yaw_deg: 90.0}
  - {start_m: [52.0, 41.0], direction_deg: 90.0, count: 3, spacing_m: 2.6, yaw_deg: 0.0}
