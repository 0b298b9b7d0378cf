# The paper's first scenario (Figs. 6-11): a rectangle in horizontal
# projection, 6 m east by 4 m north, flown counter-clockwise at 0.7 m/s.
# Four 90-degree turns per lap, 20 m per lap (28.6 s); six laps.
name: rectangle
description: 6 m x 4 m rectangle at 0.7 m/s, 90-degree turns, +0.5 m step at 60 s
start_m: [0.5, 0.5, 0.5]
drone_start_m: [0.0, 0.0, 0.0]
start_delay_s: 20
speed_m_s: 0.7
repeat: 6
duration_s: 200
altitude_steps:
  - {at_s: 60, dz_m: 0.5}
path:
  - polyline:
      points_m: [[6.5, 0.5], [6.5, 4.5], [0.5, 4.5], [0.5, 0.5]]
