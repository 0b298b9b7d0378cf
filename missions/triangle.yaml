# The paper's second scenario (Figs. 12-16): an equilateral triangle with
# 6 m sides, counter-clockwise at 0.7 m/s. Its turns are 120 degrees, sharper
# than the rectangle's. 18 m per lap (25.7 s); six laps.
name: triangle
description: equilateral triangle, 6 m sides, 120-degree turns, +0.5 m step at 60 s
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
      points_m: [[6.5, 0.5], [3.5, 5.696152], [0.5, 0.5]]
