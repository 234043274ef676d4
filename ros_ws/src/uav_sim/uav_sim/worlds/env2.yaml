# Environment 2 of the DAC-SAC paper (Sec. IV.A): five wall-type obstacles 9 m apart, each 10 m long
# (the whole corridor width) and 5 m high, each with its own opening; the irregular free area between
# the walls is what the drone can fly through. `obstacle_order` (e.g. "45231") puts wall k in slot i.
name: env2
description: "Paper Environment 2: five walls 9 m apart, each with a distinct opening."
corridor: {length: 55.0, width: 10.0, height: 5.0}
drone_radius: 0.3
start: {x: 2.0, y: 0.0, z: 1.5, yaw_deg: 0.0}
safety_zone: {x_min: 54.0, x_max: 55.0, y_min: -5.0, y_max: 5.0}
altitude: {min: 0.5, max: 4.5}
slots: [9.0, 18.0, 27.0, 36.0, 45.0]
default_order: "12345"
walls:
  - id: 1          # 2 m opening left of centre
    thickness: 0.2
    openings: [{y_min: 1.5, y_max: 3.5}]
  - id: 2          # 2 m opening right of centre
    thickness: 0.2
    openings: [{y_min: -3.5, y_max: -1.5}]
  - id: 3          # 2 m opening on the centre line
    thickness: 0.2
    openings: [{y_min: -1.0, y_max: 1.0}]
  - id: 4          # 1.8 m opening against the left side wall
    thickness: 0.2
    openings: [{y_min: 3.2, y_max: 5.0}]
  - id: 5          # two 1.5 m openings near the right side wall and left of centre
    thickness: 0.2
    openings: [{y_min: -5.0, y_max: -3.5}, {y_min: 0.5, y_max: 2.0}]
