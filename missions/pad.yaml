# A landing pad on a ground robot, for --end land-on-target: at ground level, a circle of radius 6 m
# about (0, 6) at 1 m/s, from the vehicle's own start (it boots on the pad). The robot drives on
# (ten laps) after the track's 30 s, so the landing is on a moving pad.
name: pad
description: a pad on a ground robot, a 6 m circle at 1 m/s at ground level; land on it after 30 s
start_m: [0.0, 0.0, 0.0]
drone_start_m: [0.0, 0.0, 0.0]
start_delay_s: 5
speed_m_s: 1.0
duration_s: 30
path:
  - circle: {center_m: [0.0, 6.0], turns: 5}
