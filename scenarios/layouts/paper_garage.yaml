# The paper's parking garage (shared by garage_a and garage_b): 60 m x 40 m, one level.
# West part (x < 44 m): three parking modules along x: a bay row on the south wall, drive aisle 1
# (y 5.3-11.8 m), a back-to-back double bay row (pillar line between them), drive aisle 2
# (y 22.3-29 m), a bay row, and a service strip along the north wall (west stair core).
# East part (x > 44 m): a closed ramp to the upper deck (side and end walls), the stair/elevator
# core, and a storage room in the north-east corner (transmitter location A) whose only door
# faces west. Cars are 4.5 x 1.8 x 1.5 m metal boxes on a 2.6 m pitch; pillars (0.6 m concrete)
# stand in the 0.8 m gaps between stalls, on a 7.8 m x 11.6 m grid.
# Entrances: the vehicle entrance on the west wall at aisle 1 (a closed wooden gate), a pedestrian
# door on the north wall (a closed glass door).
name: paper_garage
footprint:
  size_x_m: 60.0
  size_y_m: 40.0
  ceiling_height_m: 2.6
  slab_thickness_m: 0.3
  ceiling: true
outer_walls:
  thickness_m: 0.3
  material: concrete
  openings:
    west:
      - {center_m: 8.55, width_m: 6.0}   # vehicle entrance, drive aisle 1
    north:
      - {center_m: 40.0, width_m: 1.5}   # pedestrian door from the service strip
pillars:
  - origin_m: [4.0, 5.7]
    spacing_m: [7.8, 11.6]
    count: [7, 3]
    size_m: 0.6
    material: concrete
    skip: [[6, 0], [6, 1]]   # on the ramp, inside the stair core
walls:
  # The entrances are closed: a wooden vehicle gate in the west opening and a glass door in the
  # north one (nearly transparent to the radio, solid to the robot, which must stay inside).
  - {start_m: [0.15, 5.55], end_m: [0.15, 11.55], thickness_m: 0.05, material: wood}
  - {start_m: [39.25, 39.85], end_m: [40.75, 39.85], thickness_m: 0.02, material: glass}
  # North-west stair core (service strip), door on its east side.
  - {start_m: [0.3, 34.0], end_m: [6.0, 34.0], thickness_m: 0.25}
  - start_m: [6.0, 34.0]
    end_m: [6.0, 39.7]
    thickness_m: 0.25
    openings: [{center_m: 2.8, width_m: 1.2}]
  # Ramp to the upper deck: side walls and an end wall (the upper deck is not modelled).
  - {start_m: [49.3, 1.5], end_m: [49.3, 12.0], thickness_m: 0.25}
  - {start_m: [54.7, 1.5], end_m: [54.7, 12.0], thickness_m: 0.25}
  - {start_m: [49.3, 12.0], end_m: [54.7, 12.0], thickness_m: 0.25}
  # Stair / elevator core, door on its west side towards the parking.
  - start_m: [46.0, 16.0]
    end_m: [46.0, 23.0]
    thickness_m: 0.25
    openings: [{center_m: 3.5, width_m: 1.2}]
  - {start_m: [46.0, 23.0], end_m: [52.0, 23.0], thickness_m: 0.25}
  - {start_m: [52.0, 23.0], end_m: [52.0, 16.0], thickness_m: 0.25}
  - {start_m: [52.0, 16.0], end_m: [46.0, 16.0], thickness_m: 0.25}
  # Storage room, north-east corner (location A): one door on its west wall.
  - {start_m: [50.0, 30.0], end_m: [59.7, 30.0], thickness_m: 0.25}
  - start_m: [50.0, 30.0]
    end_m: [50.0, 39.7]
    thickness_m: 0.25
    openings: [{center_m: 2.5, width_m: 1.2}]
car_rows:
  - {start_m: [5.3, 2.8], direction_deg: 0.0, count: 15, spacing_m: 2.6, yaw_deg: 90.0, skip: [3, 9, 10]}
  - {start_m: [5.3, 14.3], direction_deg: 0.0, count: 15, spacing_m: 2.6, yaw_deg: 90.0, skip: [5, 12]}
  - {start_m: [5.3, 19.8], direction_deg: 0.0, count: 15, spacing_m: 2.6, yaw_deg: 90.0, skip: [0, 7, 8]}
  - {start_m: [5.3, 31.3], direction_deg: 0.0, count: 15, spacing_m: 2.6, yaw_deg: 90.0, skip: [4, 11]}
  # A few cars along the east wall.
  - {start_m: [57.3, 14.0], direction_deg: 90.0, count: 4, spacing_m: 2.6, yaw_deg: 0.0}
ramps:
  - {center_m: [52.0, 6.75], length_m: 10.5, width_m: 5.1, rise_m: 1.0, yaw_deg: 90.0}
