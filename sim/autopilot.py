"""The simulator's own onboard autopilot: how a velocity or position setpoint
becomes the AR Drone's four normalised commands. Pure functions.

* Velocity: the desired world velocity is rotated into the body frame; each
  horizontal axis gets a feed-forward (speed / the model's speed per unit
  command) plus a proportional term on the speed error, so the steady state
  has no error: pitch = (f* + k_v (f* - f)) / 3.778, roll likewise with 2.885.
  The climb is feed-forward only (its own time constant is 0.17 s): vertical =
  w* / 0.885. The yaw rate is feed-forward: yaw = r* / 1.265.
* Position (hold, brake, take-off, land): a proportional velocity toward the
  point, capped at ``max_speed_m_s`` horizontally and the model's climb rate
  vertically, then the velocity law above.
* Yaw angle: a proportional yaw rate toward the wanted heading.

Signs are the model's (FLU): see sim/model.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Gains:
    speed_per_pitch_m_s: float = 3.778  # the model's DC gains, from its tests
    speed_per_roll_m_s: float = 2.885
    climb_per_vertical_m_s: float = 0.885
    yaw_rate_per_cmd_rad_s: float = 1.265
    k_speed: float = 1.0  # proportional gain on the speed error
    k_pos_1_s: float = 0.8  # position -> velocity
    k_alt_1_s: float = 1.5
    k_yaw_1_s: float = 2.0
    max_speed_m_s: float = 1.0


GAINS = Gains()


def _clip(x: float, lim: float = 1.0) -> float:
    return -lim if x < -lim else (lim if x > lim else x)


def velocity_commands(
    v_des_enu_m_s: tuple[float, float, float],
    yaw_rate_des_rad_s: float,
    yaw_enu_rad: float,
    body_speed_fl_m_s: tuple[float, float],
    g: Gains = GAINS,
) -> tuple[float, float, float, float]:
    """(roll, pitch, yaw_rate, vertical) that fly the wanted ENU velocity and
    counter-clockwise yaw rate, from the current yaw and body speeds."""
    c, s = math.cos(yaw_enu_rad), math.sin(yaw_enu_rad)
    f_des = c * v_des_enu_m_s[0] + s * v_des_enu_m_s[1]
    l_des = -s * v_des_enu_m_s[0] + c * v_des_enu_m_s[1]
    f, l = body_speed_fl_m_s
    pitch = (f_des + g.k_speed * (f_des - f)) / g.speed_per_pitch_m_s
    roll = (l_des + g.k_speed * (l_des - l)) / g.speed_per_roll_m_s
    vertical = v_des_enu_m_s[2] / g.climb_per_vertical_m_s
    yaw = yaw_rate_des_rad_s / g.yaw_rate_per_cmd_rad_s
    return _clip(roll), _clip(pitch), _clip(yaw), _clip(vertical)


def toward_position(
    target_enu_m: tuple[float, float, float],
    position_enu_m: tuple[float, float, float],
    g: Gains = GAINS,
    max_climb_m_s: float | None = None,
) -> tuple[float, float, float]:
    """A capped proportional velocity (ENU m/s) toward a point."""
    vx = g.k_pos_1_s * (target_enu_m[0] - position_enu_m[0])
    vy = g.k_pos_1_s * (target_enu_m[1] - position_enu_m[1])
    h = math.hypot(vx, vy)
    if h > g.max_speed_m_s:
        vx, vy = vx * g.max_speed_m_s / h, vy * g.max_speed_m_s / h
    climb = max_climb_m_s if max_climb_m_s is not None else g.climb_per_vertical_m_s
    vz = _clip(g.k_alt_1_s * (target_enu_m[2] - position_enu_m[2]), climb)
    return vx, vy, vz


def yaw_rate_toward(yaw_des_enu_rad: float, yaw_enu_rad: float, g: Gains = GAINS) -> float:
    """A proportional counter-clockwise yaw rate (rad/s) toward a heading."""
    err = (yaw_des_enu_rad - yaw_enu_rad + math.pi) % (2 * math.pi) - math.pi
    return _clip(g.k_yaw_1_s * err, g.yaw_rate_per_cmd_rad_s)
