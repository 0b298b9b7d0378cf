"""The simulator's own onboard autopilot: how a velocity or position setpoint
becomes the AR Drone's four normalised commands. Pure functions.

* Velocity: the desired and the measured *ground* velocity (what an EKF
  gives a real autopilot, wind included) are rotated into the body frame;
  each horizontal axis gets a feed-forward (speed / the model's speed per unit
  command), a proportional and an integral term on the speed error:
  pitch = (f* + k_v e + k_i int(e)) / 3.778, e = f* - f, roll likewise with
  2.885. The integral is kept in the world frame (a wind is a world-frame
  disturbance; a body-frame integral would point the wrong way after a turn),
  clamped, frozen while a command saturates, and rotated into the body frame
  when used. It removes the steady error a wind leaves.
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
    k_int_1_s: float = 0.5  # integral gain on the speed error
    int_limit_m_s: float = 3.0  # the integral's clamp (as a speed)
    k_pos_1_s: float = 0.8  # position -> velocity
    k_alt_1_s: float = 1.5
    k_yaw_1_s: float = 2.0
    max_speed_m_s: float = 1.0


GAINS = Gains()


def _clip(x: float, lim: float = 1.0) -> float:
    return -lim if x < -lim else (lim if x > lim else x)


NO_INTEGRAL = (0.0, 0.0)


def velocity_commands(
    v_des_enu_m_s: tuple[float, float, float],
    yaw_rate_des_rad_s: float,
    yaw_enu_rad: float,
    ground_vel_en_m_s: tuple[float, float],
    integral_en_m: tuple[float, float] = NO_INTEGRAL,
    dt_s: float = 0.0,
    g: Gains = GAINS,
) -> tuple[tuple[float, float, float, float], tuple[float, float]]:
    """((roll, pitch, yaw_rate, vertical), new integral) that fly the wanted
    ENU velocity and counter-clockwise yaw rate, from the yaw, the measured
    ground velocity (east, north) and the speed-error integral (east, north,
    in m; the caller keeps it between steps; dt_s = 0 leaves it unchanged)."""
    c, s = math.cos(yaw_enu_rad), math.sin(yaw_enu_rad)
    e_e = v_des_enu_m_s[0] - ground_vel_en_m_s[0]
    e_n = v_des_enu_m_s[1] - ground_vel_en_m_s[1]
    i_e, i_n = integral_en_m
    # feed-forward + P + I, summed in ENU, then into the body frame (eq. 15's rotation)
    u_e = v_des_enu_m_s[0] + g.k_speed * e_e + g.k_int_1_s * i_e
    u_n = v_des_enu_m_s[1] + g.k_speed * e_n + g.k_int_1_s * i_n
    pitch = (c * u_e + s * u_n) / g.speed_per_pitch_m_s
    roll = (-s * u_e + c * u_n) / g.speed_per_roll_m_s
    if abs(pitch) < 1.0 and abs(roll) < 1.0:  # anti-windup: integrate only while not saturated
        lim = g.int_limit_m_s / max(g.k_int_1_s, 1e-9)
        i_e, i_n = _clip(i_e + e_e * dt_s, lim), _clip(i_n + e_n * dt_s, lim)
    vertical = v_des_enu_m_s[2] / g.climb_per_vertical_m_s
    yaw = yaw_rate_des_rad_s / g.yaw_rate_per_cmd_rad_s
    return (_clip(roll), _clip(pitch), _clip(yaw), _clip(vertical)), (i_e, i_n)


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
