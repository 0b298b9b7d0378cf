# The paper's third scenario (Figs. 17-24): a circle of radius 3 m about
# (0.5, 3.5), entered at its southern point, counter-clockwise at 0.7 m/s.
# 18.85 m per lap (26.9 s); six laps.
name: circle
description: circle of radius 3 m at 0.7 m/s, +0.5 m step at 60 s
start_m: [0.5, 0.5, 0.5]
drone_start_m: [0.0, 0.0, 0.0]
start_delay_s: 20
speed_m_s: 0.7
duration_s: 200
altitude_steps:
  - {at_s: 60, dz_m: 0.5}
path:
  - circle: {center_m: [0.5, 3.5], turns: 6}
