# Two vehicles about the figure eight (figure_eight.yaml), abreast, 3 m apart in the target's heading
# frame: at the crossing the turn changes hands and the two slots' paths cross. PX4's pair of the SITL
# tier (two SIH instances).
name: figure_eight_two
description: two vehicles abreast, 3 m apart, about the figure eight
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
  slots_m: [[0, -1.5], [0, 1.5]]
