# Three vehicles about the figure eight (figure_eight.yaml): abreast, 2 m apart,
# in the target's heading frame. On each lobe the inner vehicle sits near the
# lobe's centre and the outer one flies twice the target's radius; at the
# crossing the turn changes hands, and the two outer slots' paths cross.
name: figure_eight_three
description: three vehicles abreast, 2 m apart, about the figure eight
start_m: [0.5, 0.5, 1.5]
drone_start_m: [0.0, 0.0, 0.0]
start_delay_s: 20
speed_m_s: 0.7
duration_s: 200
path:
  - figure_eight: {center_m: [0.5, 0.5], radius_m: 2.0, turns: 5}
formation:
  frame: heading
  min_separation_m: 1.0
  slots_m: [[0, -2], [0, 0], [0, 2]]
