# A moving target for a second apf-sim (apf-sim --mission missions/circle_target.yaml):
# it takes the circle of circle.yaml at 1.5 m altitude, starting 5 s after boot.
name: circle_target
description: the circle of circle.yaml flown at 1.5 m by a target vehicle
start_m: [0.5, 0.5, 1.5]
start_delay_s: 5
speed_m_s: 0.7
duration_s: 200
path:
  - circle: {center_m: [0.5, 3.5], turns: 7}
