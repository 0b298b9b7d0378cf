# The circle (circle.yaml) with a pole on its path: a vertical cylinder of
# radius 0.3 m at the circle's eastern point, kept 0.5 m clear. The target
# drives through the pole; the vehicle goes round it (core/obstacles.py).
name: circle_pole
description: circle of radius 3 m at 0.7 m/s with a pole on the path, +0.5 m step at 60 s
start_m: [0.5, 0.5, 0.5]
drone_start_m: [0.0, 0.0, 0.0]
start_delay_s: 20
speed_m_s: 0.7
duration_s: 200
altitude_steps:
  - {at_s: 60, dz_m: 0.5}
path:
  - circle: {center_m: [0.5, 3.5], turns: 6}
obstacles:
  - cylinder: {center_m: [3.5, 3.5], radius_m: 0.3, margin_m: 0.5, name: pole}
