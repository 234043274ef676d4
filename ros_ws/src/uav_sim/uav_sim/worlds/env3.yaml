# Environment 3 of the DAC-SAC paper (Sec. IV.E): a new corridor that mixes cylinders of
# Environment 1 with walls of Environment 2, in an arrangement found in neither.
name: env3
description: "Paper Environment 3: Env1 cylinder ranks interleaved with Env2 walls."
corridor: {length: 55.0, width: 10.0, height: 5.0}
drone_radius: 0.3
start: {x: 2.0, y: 0.0, z: 1.5, yaw_deg: 0.0}
safety_zone: {x_min: 54.0, x_max: 55.0, y_min: -5.0, y_max: 5.0}
altitude: {min: 0.5, max: 4.5}
cylinders:
  # a rank like Env1 obstacles 5-7
  - {id: 1, x: 10.0, y: 2.0, radius: 0.5}
  - {id: 2, x: 10.0, y: 0.0, radius: 0.5}
  - {id: 3, x: 10.0, y: -2.0, radius: 0.5}
  # a rank like Env1 obstacles 12-16 (blocks both side walls)
  - {id: 4, x: 24.0, y: 4.0, radius: 0.5}
  - {id: 5, x: 24.0, y: 2.0, radius: 0.5}
  - {id: 6, x: 24.0, y: 0.0, radius: 0.5}
  - {id: 7, x: 24.0, y: -2.0, radius: 0.5}
  - {id: 8, x: 24.0, y: -4.0, radius: 0.5}
  # a tight rank like Env1 obstacles 8-11 (pass round its ends)
  - {id: 9, x: 38.0, y: 2.25, radius: 0.5}
  - {id: 10, x: 38.0, y: 0.75, radius: 0.5}
  - {id: 11, x: 38.0, y: -0.75, radius: 0.5}
  - {id: 12, x: 38.0, y: -2.25, radius: 0.5}
walls:
  - id: 1          # Env2 wall 2 (opening right of centre)
    x: 17.0
    openings: [{y_min: -3.5, y_max: -1.5}]
  - id: 2          # Env2 wall 1 (opening left of centre)
    x: 31.0
    openings: [{y_min: 1.5, y_max: 3.5}]
  - id: 3          # Env2 wall 3 (opening on the centre line)
    x: 46.0
    openings: [{y_min: -1.0, y_max: 1.0}]
