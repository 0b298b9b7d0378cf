# Two vehicles about the circle with its pole (circle_pole.yaml): abreast,
# 2 m apart, in the target's heading frame. The first one's slot drives
# through the pole and the second's 2 m outside it: the first goes round the
# pole on its side away from its neighbour, or between the two. PX4's pair
# (two SIH instances), as circle_pole_three.yaml is ArduCopter's three.
name: circle_pole_two
description: two vehicles abreast, 2 m apart, about the circle with a pole on its path
start_m: [0.5, 0.5, 1.5]
drone_start_m: [0.0, 0.0, 0.0]
start_delay_s: 20
speed_m_s: 0.7
duration_s: 200
path:
  - circle: {center_m: [0.5, 3.5], turns: 6}
obstacles:
  - cylinder: {center_m: [3.5, 3.5], radius_m: 0.3, margin_m: 0.5, name: pole}
formation:
  frame: heading
  min_separation_m: 1.0
  slots_m: [[0, 0], [0, -2]]
