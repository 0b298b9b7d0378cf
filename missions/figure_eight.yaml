# The paper's Fig. 25: a figure eight of two tangent circles of radius 2 m,
# east and west of the start, crossing at (0.5, 0.5). The east lobe is flown
# counter-clockwise, the west lobe clockwise. 25.1 m per figure (35.9 s); five.
name: figure_eight
description: figure eight of two 2 m circles at 0.7 m/s, +0.5 m step at 60 s
start_m: [0.5, 0.5, 0.5]
drone_start_m: [0.0, 0.0, 0.0]
start_delay_s: 20
speed_m_s: 0.7
duration_s: 200
altitude_steps:
  - {at_s: 60, dz_m: 0.5}
path:
  - figure_eight: {center_m: [0.5, 0.5], radius_m: 2.0, turns: 5}
