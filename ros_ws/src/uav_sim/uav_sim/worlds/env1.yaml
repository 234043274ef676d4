# Environment 1 of the DAC-SAC paper (Sec. IV.A): 21 vertical cylinders of 1 m diameter in a
# 55 x 10 x 5 m closed corridor. The paper's text gives only the spacings, Fig. 5 is not in the
# text; docs/worlds.md explains how this layout reads it. Obstacles are in ranks across the corridor:
#   1-4   : one rank of 4, 2 m apart across, 8 m before the next rank
#   5-7   : one rank of 3, 2 m apart across, 6 m before the next rank
#   8-11  : one rank of 4, 1.5 m apart across (too tight to pass between: fly round the ends), 6 m on
#   12-16 : one rank of 5, 2 m apart across (wall gaps of 0.5 m: fly between), 6 m on
#   17-21 : 17-20 a rank of 4, 2 m apart across, shifted 1 m against 12-16; 21 alone 6 m further on the
#           centre line. 12-21 all sit on one lattice of 6 m along x and 2 m across y.
name: env1
description: "Paper Environment 1: 21 cylinders of 1 m diameter in five ranks."
corridor: {length: 55.0, width: 10.0, height: 5.0}
drone_radius: 0.3
start: {x: 2.0, y: 0.0, z: 1.5, yaw_deg: 0.0}
safety_zone: {x_min: 54.0, x_max: 55.0, y_min: -5.0, y_max: 5.0}
altitude: {min: 0.5, max: 4.5}
cylinders:
  - {id: 1, x: 12.0, y: 3.0, radius: 0.5}
  - {id: 2, x: 12.0, y: 1.0, radius: 0.5}
  - {id: 3, x: 12.0, y: -1.0, radius: 0.5}
  - {id: 4, x: 12.0, y: -3.0, radius: 0.5}
  - {id: 5, x: 20.0, y: 2.0, radius: 0.5}
  - {id: 6, x: 20.0, y: 0.0, radius: 0.5}
  - {id: 7, x: 20.0, y: -2.0, radius: 0.5}
  - {id: 8, x: 26.0, y: 2.25, radius: 0.5}
  - {id: 9, x: 26.0, y: 0.75, radius: 0.5}
  - {id: 10, x: 26.0, y: -0.75, radius: 0.5}
  - {id: 11, x: 26.0, y: -2.25, radius: 0.5}
  - {id: 12, x: 32.0, y: 4.0, radius: 0.5}
  - {id: 13, x: 32.0, y: 2.0, radius: 0.5}
  - {id: 14, x: 32.0, y: 0.0, radius: 0.5}
  - {id: 15, x: 32.0, y: -2.0, radius: 0.5}
  - {id: 16, x: 32.0, y: -4.0, radius: 0.5}
  - {id: 17, x: 38.0, y: 3.0, radius: 0.5}
  - {id: 18, x: 38.0, y: 1.0, radius: 0.5}
  - {id: 19, x: 38.0, y: -1.0, radius: 0.5}
  - {id: 20, x: 38.0, y: -3.0, radius: 0.5}
  - {id: 21, x: 44.0, y: 0.0, radius: 0.5}
