"""The APF tracking law of Kownacki, Sensors 2024, 24, 1343 (eqs. 11-20).

Pure functions: state, target and gains in, a command and its parts out. No
I/O, no clock. All vectors are in the world frame ENU (see ``frames``); the
body frame of eq. 15 is FLU; yaw is counter-clockwise from east.

Two implementations of the same equations live here:

* :func:`track` - scalar, plain ``math``; the controller and the offline
  simulator call it once per control period (a few microseconds).
* :func:`track_batch` - numpy, vectorised across N independent runs, for
  parameter sweeps. A property test pins it to :func:`track`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .fence import Fence
from .obstacles import Avoidance, ObstacleField
from .frames import Vec3, world_enu_to_body_flu, wrap_pi


@dataclass(frozen=True, slots=True)
class LawParams:
    """Gains and limits of the law.

    v_max_m_s: saturation of the gradient's length (eq. 13), m/s; >= 0.
    dead_zone_m: radius R around the target inside which V = 0; 0 disables,
        ``math.inf`` makes V vanish everywhere (the same as v_max_m_s = 0).
    k_yaw: k_psi of eq. 20, dimensionless.
    k_vh: k_Vh of eq. 19, 1/(m/s).
    vcr_limit_m_s: upper limit of |V_Cr(x,y)| in eqs. 17-18, m/s (paper: 1.0).
    min_course_speed_m_s: below this horizontal |V_C| the yaw-rate command is
        zero instead of chasing atan2 of a vanishing vector. 0 is the paper.
    """

    v_max_m_s: float = 3.78
    dead_zone_m: float = 0.0
    k_yaw: float = 1.0
    k_vh: float = 1.0
    vcr_limit_m_s: float = 1.0
    min_course_speed_m_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ("v_max_m_s", "dead_zone_m", "k_yaw", "k_vh", "vcr_limit_m_s", "min_course_speed_m_s"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or math.isnan(value) or value < 0:
                raise ValueError(f"{name} must be a number >= 0, got {value!r}")
            if math.isinf(value) and name != "dead_zone_m":
                raise ValueError(f"{name} must be finite, got {value!r}")


@dataclass(frozen=True, slots=True)
class VehicleScales:
    """What the AR Drone's normalised commands stand for (ardrone-model.md).

    pitch_speed_m_s, roll_speed_m_s: the speed scales of eqs. 17-18 (3.78 and
        2.88 m/s in the paper).
    climb_speed_m_s: the climb rate of a full vertical command (0.885 m/s).
    yaw_rate_rad_s: the yaw rate of a full yaw command (1.265 rad/s).
    pitch_angle_rad, roll_angle_rad: the tilt of a full pitch or roll command
        (the DC gains 0.408 and 0.278 rad), for attitude setpoints.
    pitch_drag_1_s, roll_drag_1_s: the poles of the identified tilt->speed
        responses (0.665 and 0.460 1/s: the drag), which the preview law's
        inverse of the model needs besides the speed scales.
    """

    pitch_speed_m_s: float = 3.78
    roll_speed_m_s: float = 2.88
    climb_speed_m_s: float = 0.885
    yaw_rate_rad_s: float = 1.265
    pitch_angle_rad: float = 0.4083
    roll_angle_rad: float = 0.2777
    pitch_drag_1_s: float = 0.665041
    roll_drag_1_s: float = 0.459552

    def __post_init__(self) -> None:
        for name in self.__slots__:
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


@dataclass(frozen=True, slots=True)
class Commands:
    """The AR Drone's four normalised commands, each in [-1, 1], FLU signs:
    roll > 0 flies left, pitch > 0 forward, yaw_rate > 0 counter-clockwise,
    vertical > 0 climbs."""

    roll: float
    pitch: float
    yaw_rate: float
    vertical: float

    def as_tuple(self) -> tuple[float, float, float, float]:
        return (self.roll, self.pitch, self.yaw_rate, self.vertical)


@dataclass(frozen=True, slots=True)
class VelocitySetpoint:
    """The same command for autopilots that take velocity: ENU m/s and a
    counter-clockwise yaw rate in rad/s."""

    velocity_enu_m_s: Vec3
    yaw_rate_enu_rad_s: float


@dataclass(frozen=True, slots=True)
class LawOutput:
    """The command and every part of the law that produced it."""

    v_grad_enu_m_s: Vec3  # V, eq. 13
    v_target_enu_m_s: Vec3  # V_T
    v_cmd_enu_m_s: Vec3  # V_C, eq. 14
    v_cr_flu_m_s: Vec3  # V_Cr, eq. 15
    bearing_rad: float  # psi_B, eq. 16
    heading_error_rad: float  # the wrapped error of eq. 20
    saturated: bool  # eq. 13's second branch was taken
    in_dead_zone: bool  # |p_R - p_T| < R, so V = 0
    horizontal_limited: bool  # |V_Cr(x,y)| hit vcr_limit_m_s
    commands: Commands  # eqs. 17-20
    velocity: VelocitySetpoint
    # beyond the paper (the preview law, ``preview.py``): the acceleration fed forward, ENU m/s^2
    accel_ff_enu_m_s2: Vec3 | None = None
    # beyond the paper (``obstacles.py``): what the obstacles' field and filter did to V_C
    avoidance: Avoidance | None = None


def _clip1(x: float) -> float:
    return -1.0 if x < -1.0 else (1.0 if x > 1.0 else x)


def attraction(drone_enu_m: Vec3, target_enu_m: Vec3, params: LawParams) -> tuple[Vec3, bool, bool]:
    """V of eqs. 11-13 with the dead zone: (V, saturated, in_dead_zone)."""
    dx = drone_enu_m[0] - target_enu_m[0]
    dy = drone_enu_m[1] - target_enu_m[1]
    dz = drone_enu_m[2] - target_enu_m[2]
    distance = math.hypot(dx, dy, dz)  # hypot: no underflow for tiny offsets
    if distance < params.dead_zone_m:
        return (0.0, 0.0, 0.0), False, True
    # eq. 12: grad U = 2 (p_R - p_T), so |grad U| = 2 |p_R - p_T|
    grad_len = 2.0 * distance
    if grad_len == 0.0 or params.v_max_m_s == 0.0:
        # V is zero: return +0.0 so that V_T + V keeps V_T's exact value (a
        # -0.0 would flip atan2 of a zero course from 0 to pi in eq. 20).
        return (0.0, 0.0, 0.0), grad_len > 0.0, False
    # (+ 0.0: a component of zero offset is +0.0, never -0.0, which V_T + V would carry into atan2 of a zero
    # course in eq. 20, as above; track_batch does the same)
    if grad_len <= params.v_max_m_s:  # eq. 13, first branch: V = -grad U
        return (-2.0 * dx + 0.0, -2.0 * dy + 0.0, -2.0 * dz + 0.0), False, False
    scale = params.v_max_m_s / grad_len  # eq. 13, second branch
    return (-2.0 * dx * scale + 0.0, -2.0 * dy * scale + 0.0, -2.0 * dz * scale + 0.0), True, False


def track(
    drone_enu_m: Vec3,
    yaw_enu_rad: float,
    target_enu_m: Vec3,
    target_vel_enu_m_s: Vec3,
    params: LawParams,
    scales: VehicleScales,
    fence: Fence | None = None,
    obstacles: ObstacleField | None = None,
    drone_vel_enu_m_s: Vec3 | None = None,
    t_s: float | None = None,
) -> LawOutput:
    """One evaluation of eqs. 11-20.

    drone_enu_m, target_enu_m: positions p_R, p_T in ENU metres.
    yaw_enu_rad: the drone's heading psi, counter-clockwise from east.
    target_vel_enu_m_s: V_T, the target's velocity in ENU m/s.
    fence: beyond the paper, V_C limited so that the drone stays inside it.
    obstacles: beyond the paper, their repulsion and vortex added to V_C, and its filter (``obstacles.py``),
        which also reads the drone's measured velocity (ENU m/s) if given, and the time t_s (s) for the
        vortex's stall timer.
    """
    v, saturated, in_dead_zone = attraction(drone_enu_m, target_enu_m, params)
    # eq. 14: V_C = V_T + V
    vc = (target_vel_enu_m_s[0] + v[0], target_vel_enu_m_s[1] + v[1], target_vel_enu_m_s[2] + v[2])
    vc, avoidance = shaped(drone_enu_m, vc, target_enu_m, fence, obstacles, drone_vel_enu_m_s, params.vcr_limit_m_s,
                           t_s)
    out = commands_of(v, target_vel_enu_m_s, vc, yaw_enu_rad, saturated, in_dead_zone, params, scales)
    return out if avoidance is None else replace(out, avoidance=avoidance)


def shaped(drone_enu_m: Vec3, vc: Vec3, target_enu_m: Vec3, fence: Fence | None,
           obstacles: ObstacleField | None, drone_vel_enu_m_s: Vec3 | None = None,
           speed_limit_m_s: float | None = None, t_s: float | None = None) -> tuple[Vec3, Avoidance | None]:
    """V_C (eq. 14) kept inside the fence and clear of the obstacles, the obstacles' filter last
    (``speed_limit_m_s``: what the output scales V_C's horizontal part down to; ``t_s``: the time, for the
    vortex's stall timer; ``ObstacleField.shape``)."""
    wanted = vc
    if fence is not None:
        vc = fence.limit(drone_enu_m, vc)
    if obstacles is None or not obstacles.obstacles:
        return vc, None
    return obstacles.shape(drone_enu_m, vc, wanted, target_enu_m, drone_vel_enu_m_s, speed_limit_m_s, t_s)


def commands_of(v: Vec3, target_vel_enu_m_s: Vec3, vc: Vec3, yaw_enu_rad: float, saturated: bool,
                in_dead_zone: bool, params: LawParams, scales: VehicleScales) -> LawOutput:
    """Eqs. 15-20: V_C (and the parts that made it) into the four commands and the velocity setpoint."""
    # eq. 15: rotate V_C by the heading into the body frame
    vcr = world_enu_to_body_flu(vc, yaw_enu_rad)
    # eq. 16: the bearing of V_Cr in the body frame
    bearing = math.atan2(vcr[1], vcr[0])
    # eqs. 17-18, |V_Cr(x,y)| limited to [0, vcr_limit]
    vcr_len = math.hypot(vcr[0], vcr[1])
    horizontal_limited = vcr_len > params.vcr_limit_m_s
    vcr_len_lim = params.vcr_limit_m_s if horizontal_limited else vcr_len
    roll = _clip1(vcr_len_lim / scales.roll_speed_m_s * math.sin(bearing))
    pitch = _clip1(vcr_len_lim / scales.pitch_speed_m_s * math.cos(bearing))
    # eq. 19
    vertical = _clip1(params.k_vh * vc[2])
    # eq. 20, the heading error wrapped into [-pi, pi]
    vc_h = math.hypot(vc[0], vc[1])
    if vc_h > params.min_course_speed_m_s or params.min_course_speed_m_s == 0.0:
        heading_error = wrap_pi(math.atan2(vc[1], vc[0]) - yaw_enu_rad)
    else:
        heading_error = 0.0
    yaw_rate = _clip1(params.k_yaw * heading_error / math.pi)

    h_scale = vcr_len_lim / vc_h if vc_h > 0.0 else 0.0
    velocity = VelocitySetpoint(
        (vc[0] * h_scale, vc[1] * h_scale, vertical * scales.climb_speed_m_s),
        yaw_rate * scales.yaw_rate_rad_s,
    )
    return LawOutput(
        v_grad_enu_m_s=v,
        v_target_enu_m_s=(target_vel_enu_m_s[0], target_vel_enu_m_s[1], target_vel_enu_m_s[2]),
        v_cmd_enu_m_s=vc,
        v_cr_flu_m_s=vcr,
        bearing_rad=bearing,
        heading_error_rad=heading_error,
        saturated=saturated,
        in_dead_zone=in_dead_zone,
        horizontal_limited=horizontal_limited,
        commands=Commands(roll, pitch, yaw_rate, vertical),
        velocity=velocity,
    )


@dataclass(frozen=True, slots=True)
class BatchParams:
    """LawParams for N runs at once: each field an array of shape (N,)."""

    v_max_m_s: np.ndarray
    dead_zone_m: np.ndarray
    k_yaw: np.ndarray
    k_vh: np.ndarray
    vcr_limit_m_s: np.ndarray
    min_course_speed_m_s: np.ndarray

    @classmethod
    def stack(cls, params: list[LawParams]) -> BatchParams:
        return cls(*(np.array([getattr(p, f) for p in params], dtype=float) for f in cls.__slots__))


def track_batch(
    drone_enu_m: np.ndarray,
    yaw_enu_rad: np.ndarray,
    target_enu_m: np.ndarray,
    target_vel_enu_m_s: np.ndarray,
    params: BatchParams,
    scales: VehicleScales,
) -> np.ndarray:
    """Eqs. 11-20 for N runs: positions (N, 3), yaw (N,), target (N, 3) or
    (3,). Returns the commands as (N, 4): roll, pitch, yaw_rate, vertical."""
    d = drone_enu_m - target_enu_m
    distance = np.hypot(np.hypot(d[:, 0], d[:, 1]), d[:, 2])
    grad_len = 2.0 * distance
    # eq. 13 with the dead zone
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(grad_len <= params.v_max_m_s, 1.0, params.v_max_m_s / grad_len)
    scale = np.where(distance < params.dead_zone_m, 0.0, scale)
    vc = target_vel_enu_m_s + ((-2.0 * scale)[:, None] * d + 0.0)  # eq. 14; + 0.0 clears -0.0 as in track()
    c, s = np.cos(yaw_enu_rad), np.sin(yaw_enu_rad)
    vcr_x = c * vc[:, 0] + s * vc[:, 1]  # eq. 15
    vcr_y = -s * vc[:, 0] + c * vc[:, 1]
    bearing = np.arctan2(vcr_y, vcr_x)  # eq. 16
    vcr_len = np.minimum(np.hypot(vcr_x, vcr_y), params.vcr_limit_m_s)
    out = np.empty((d.shape[0], 4))
    out[:, 0] = vcr_len / scales.roll_speed_m_s * np.sin(bearing)  # eq. 17
    out[:, 1] = vcr_len / scales.pitch_speed_m_s * np.cos(bearing)  # eq. 18
    vc_h = np.hypot(vc[:, 0], vc[:, 1])
    err = np.mod(np.arctan2(vc[:, 1], vc[:, 0]) - yaw_enu_rad + np.pi, 2 * np.pi) - np.pi
    err = np.where((vc_h > params.min_course_speed_m_s) | (params.min_course_speed_m_s == 0.0), err, 0.0)
    out[:, 2] = params.k_yaw * err / np.pi  # eq. 20
    out[:, 3] = params.k_vh * vc[:, 2]  # eq. 19
    np.clip(out, -1.0, 1.0, out=out)
    return out
