"""Output stages: what turns the law's V_C (eq. 14) and yaw-rate command
(eq. 20) into an attitude setpoint, per airframe.

* ``ardrone``: the paper's eqs. 17-20. A tilt stands for a speed, which is
  right for the AR Drone 2.0: its identified pitch->speed response is first
  order and drag dominated, so a held tilt settles at a speed.
* ``multirotor``: a real multirotor has little drag, and a held tilt makes it
  accelerate without bound. So the tilt comes from an acceleration: a
  velocity loop closed on the measured velocity (LOCAL_POSITION_NED's vx, vy,
  vz), plus the wanted acceleration dV_C/dt as feed-forward,

      a = K_v (V_C - v) + dV_C/dt,       |a_h| <= g tan(tilt_max),

  turned into a tilt through gravity in the body frame at the current yaw
  (pitch_forward = atan(a_x / g), roll_left = atan(a_y cos(pitch) / g)).
  Thrust follows the autopilot's meaning of it: on ArduPilot a climb-rate
  demand around 0.5, scaled by WPNAV_SPEED_UP above and WPNAV_SPEED_DN below;
  on PX4 normalised collective thrust, from a vertical velocity loop around a
  hover-thrust estimate that an integrator keeps up to date.
  The quaternion carries an absolute yaw: the current yaw advanced by the
  commanded rate over one period, with that rate as feed-forward.

Pure: state in, setpoint out, the stage's own memory (the last V_C, the
hover estimate) in the object. Frames: ENU in, MAVLink's (FRD in NED) out,
through ``frames``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from . import frames
from .argtypes import require_non_negative
from .frames import Vec3
from .kinds import LawName

G_M_S2 = 9.80665
AIRFRAMES = ("ardrone", "multirotor")
# what the speed gains after an acceleration is asked of it: the attitude's lag and the velocity's reply (on
# ArduCopter SITL a velocity loop capped at 1.5 m/s flew 1.87 m/s in the truth without it, 1.60 with 0.4 s)
GOVERNOR_LAG_S = 0.7


def governed(a_en: tuple[float, float], v_en: tuple[float, float], limit_m_s: float) -> tuple[float, float]:
    """The horizontal acceleration (ENU m/s^2) with its part along the velocity held to what keeps the speed,
    one lag ahead, within ``limit_m_s``: an acceleration along it only while the speed has room, and a brake
    once beyond it. Across the velocity (a turn) it is left as it is."""
    speed = math.hypot(v_en[0], v_en[1])
    if speed < 1e-6:
        return a_en
    ue, un = v_en[0] / speed, v_en[1] / speed
    along, allowed = a_en[0] * ue + a_en[1] * un, (limit_m_s - speed) / GOVERNOR_LAG_S
    if along <= allowed:
        return a_en
    return a_en[0] - (along - allowed) * ue, a_en[1] - (along - allowed) * un


@dataclass(frozen=True, slots=True)
class MultirotorParams:
    """Gains and limits of the multirotor stage.

    k_v_1_s: horizontal velocity-loop gain, 1/s.
    k_vi_1_s2: its integral gain, 1/s^2: the steady tilt that drag needs (PX4's SIH airframe
        flew at 0.7 of V_C without it); the integral is held within half the tilt limit.
    tilt_max_deg: the tilt limit.
    feed_forward: add dV_C/dt (about a third of the error goes without it).
    ff_filter_s: time constant of the low-pass on dV_C/dt, s.
    climb_up_m_s, climb_down_m_s: ArduPilot's WPNAV_SPEED_UP and WPNAV_SPEED_DN
        (read from the vehicle; these are its defaults).
    hover_thrust: PX4's hover thrust, the estimate's start (SIH: about 0.5).
    k_vz_1_s: PX4's vertical velocity-loop gain, 1/s.
    k_hover_1_s: how fast the hover estimate follows a steady climb error, 1/s.
    climb_lead_s: with a law's own feed-forward (the preview law), a climb-rate thrust asks for the
        climb this much ahead (v_up + lead * a_up): ArduCopter shapes a climb-rate demand, and without
        the lead the altitude step overshot by 0.35 m on its SITL (0.15-0.4 s all did better).
    """

    k_v_1_s: float = 3.0
    k_vi_1_s2: float = 1.0
    tilt_max_deg: float = 20.0
    feed_forward: bool = True
    ff_filter_s: float = 0.1
    climb_up_m_s: float = 2.5
    climb_down_m_s: float = 1.5
    hover_thrust: float = 0.5
    k_vz_1_s: float = 2.0
    k_hover_1_s: float = 0.5
    climb_lead_s: float = 0.3

    def __post_init__(self) -> None:
        for name in ("k_v_1_s", "k_vi_1_s2", "ff_filter_s", "climb_up_m_s", "climb_down_m_s", "k_vz_1_s",
                     "k_hover_1_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if not 1.0 <= self.tilt_max_deg <= 45.0:
            raise ValueError(f"tilt_max_deg must be in 1..45, got {self.tilt_max_deg!r}")
        if not 0.05 <= self.hover_thrust <= 0.95:
            raise ValueError(f"hover_thrust must be in 0.05..0.95, got {self.hover_thrust!r}")
        if self.climb_up_m_s <= 0 or self.climb_down_m_s <= 0:
            raise ValueError("climb_up_m_s and climb_down_m_s must be > 0")


def for_law(law: str, preview) -> MultirotorParams:
    """The stage's defaults for a law: the preview law's K_v (its feed-forward is the reference's
    acceleration; the paper's is the derivative of V_C, which a higher gain turns into an oscillation)."""
    return MultirotorParams(k_v_1_s=preview.k_v_1_s) if law == LawName.PREVIEW else MultirotorParams()


class VelocityBlend:
    """The measured velocity, made consistent with the position estimate the law steers.

    An estimator may report a velocity that drifts from the rate of its own position estimate: on
    PX4's SIH airframe the two differ by 0.2 m/s RMS over 5 s windows, on ArduCopter SITL by 0.02.
    A velocity loop closed on such a velocity (V_C - v) holds the position off the target by about
    the drift over the law's gradient gain. So over each interval between two position samples the
    difference between the position's rate and the mean reported velocity,

        d_k = (p_k - p_k-1) / dt - (v_k + v_k-1) / 2,   each held within max_step_m_s,

    is low-passed with time constant tau and added to the reported velocity: its high frequencies
    are the autopilot's velocity, its low ones the position's rate. Consistent reports pass
    through (d = 0 but for the trapezoid's error); an estimator's reset is a bounded kick, not a
    speed. A gap longer than ``reset_after_s`` starts it again; tau = 0 passes the reports through.
    """

    def __init__(self, tau_s: float, max_step_m_s: float = 1.0, reset_after_s: float = 1.0) -> None:
        self.tau_s, self.max_step_m_s, self.reset_after_s = tau_s, max_step_m_s, reset_after_s
        require_non_negative(self, ("tau_s", "max_step_m_s", "reset_after_s"))
        self._last: tuple[float, Vec3, Vec3] | None = None  # (t_s, position, reported velocity)
        self.drift_enu_m_s: Vec3 = (0.0, 0.0, 0.0)

    def add(self, t_s: float, position_enu_m: Vec3, velocity_enu_m_s: Vec3) -> Vec3:
        """The blended velocity for this sample (times in the vehicle's seconds, increasing)."""
        last, self._last = self._last, (t_s, position_enu_m, velocity_enu_m_s)
        if self.tau_s == 0.0:
            return velocity_enu_m_s
        if last is None or not 0.0 < t_s - last[0] <= self.reset_after_s:
            self.drift_enu_m_s = (0.0, 0.0, 0.0)
        else:
            dt, m = t_s - last[0], self.max_step_m_s
            k = dt / (self.tau_s + dt)
            self.drift_enu_m_s = tuple(  # type: ignore[assignment]
                b + k * (min(m, max(-m, (p - p0) / dt - 0.5 * (v + v0))) - b)
                for b, p, p0, v, v0 in zip(self.drift_enu_m_s, position_enu_m, last[1], velocity_enu_m_s, last[2],
                                           strict=True))
        return (velocity_enu_m_s[0] + self.drift_enu_m_s[0], velocity_enu_m_s[1] + self.drift_enu_m_s[1],
                velocity_enu_m_s[2] + self.drift_enu_m_s[2])


@dataclass(frozen=True, slots=True)
class AttitudeSetpoint:
    """SET_ATTITUDE_TARGET's content: MAVLink Euler angles (body FRD in NED), the
    body yaw rate (FRD, clockwise positive) and thrust in 0..1."""

    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    yaw_rate_rad_s: float
    thrust: float

    @property
    def q_wxyz(self) -> tuple[float, float, float, float]:
        return frames.euler_to_quaternion(self.roll_rad, self.pitch_rad, self.yaw_rad)


class MultirotorStage:
    """The velocity loop of a multirotor; one per flight (it remembers the last V_C)."""

    def __init__(self, params: MultirotorParams = MultirotorParams(), thrust: str = "climb-rate",
                 period_s: float = 0.05) -> None:
        if thrust not in ("climb-rate", "collective"):
            raise ValueError(f"thrust is 'climb-rate' or 'collective', got {thrust!r}")
        self.p, self.thrust_kind, self.period_s = params, thrust, period_s
        self.hover = params.hover_thrust
        self._last: tuple[float, Vec3] | None = None  # (t_s, V_C)
        self._accel_ff: Vec3 = (0.0, 0.0, 0.0)
        self._integral = (0.0, 0.0)  # of the horizontal velocity error, as an acceleration (ENU)
        self.speed_limit_m_s: float | None = None  # a flight's speed limit, held by ``governed``

    def step(self, t_s: float, vc_enu_m_s: Vec3, v_enu_m_s: Vec3, yaw_enu_rad: float,
             yaw_rate_enu_rad_s: float, accel_ff_enu_m_s2: Vec3 | None = None) -> AttitudeSetpoint:
        """accel_ff_enu_m_s2: the law's own feed-forward (the preview law's reference acceleration),
        used instead of the derivative of V_C."""
        p = self.p
        dt = t_s - self._last[0] if self._last is not None else 0.0
        if self._last is not None and dt > 0:
            raw = tuple((a - b) / dt for a, b in zip(vc_enu_m_s, self._last[1], strict=True))
            k = dt / (p.ff_filter_s + dt)
            self._accel_ff = tuple(f + k * (r - f) for f, r in zip(self._accel_ff, raw, strict=True))  # type: ignore[assignment]
        if dt > 1.0 or dt <= 0:  # a first step, or a gap: no derivative across it
            self._accel_ff = (0.0, 0.0, 0.0)
        self._last = (t_s, vc_enu_m_s)
        ff = self._accel_ff if p.feed_forward else (0.0, 0.0, 0.0)
        if accel_ff_enu_m_s2 is not None and p.feed_forward:
            ff = accel_ff_enu_m_s2
        err_e, err_n = vc_enu_m_s[0] - v_enu_m_s[0], vc_enu_m_s[1] - v_enu_m_s[1]
        a_max = G_M_S2 * math.tan(math.radians(p.tilt_max_deg))
        if 0 < dt <= 1.0:
            i_e, i_n = self._integral[0] + p.k_vi_1_s2 * err_e * dt, self._integral[1] + p.k_vi_1_s2 * err_n * dt
            i_len, i_max = math.hypot(i_e, i_n), 0.5 * a_max
            self._integral = (i_e * i_max / i_len, i_n * i_max / i_len) if i_len > i_max else (i_e, i_n)
        a_e = p.k_v_1_s * err_e + ff[0] + self._integral[0]
        a_n = p.k_v_1_s * err_n + ff[1] + self._integral[1]
        if self.speed_limit_m_s is not None:
            a_e, a_n = governed((a_e, a_n), (v_enu_m_s[0], v_enu_m_s[1]), self.speed_limit_m_s)
        norm = math.hypot(a_e, a_n)
        if norm > a_max:
            a_e, a_n = a_e * a_max / norm, a_n * a_max / norm
        ax, ay, _ = frames.world_enu_to_body_flu((a_e, a_n, 0.0), yaw_enu_rad)
        pitch_fwd = math.atan2(ax, G_M_S2)
        roll_left = math.atan2(ay * math.cos(pitch_fwd), G_M_S2)
        roll, pitch = frames.tilt_flu_to_mavlink(roll_left, pitch_fwd)
        period = dt if 0 < dt <= 1.0 else self.period_s
        yaw_ned = frames.wrap_pi(frames.yaw_enu_to_ned(yaw_enu_rad + yaw_rate_enu_rad_s * period))
        return AttitudeSetpoint(roll, pitch, yaw_ned, frames.yaw_rate_enu_to_ned(yaw_rate_enu_rad_s),
                                self._thrust(vc_enu_m_s[2], v_enu_m_s[2], ff[2], roll, pitch, dt,
                                             lead=accel_ff_enu_m_s2 is not None))

    def _thrust(self, vc_up: float, v_up: float, ff_up: float, roll: float, pitch: float, dt: float,
                lead: bool = False) -> float:
        p = self.p
        if self.thrust_kind == "climb-rate":  # ArduPilot: 0.5 holds, the rest scales to a climb rate
            if lead:  # the law's own feed-forward: the climb asked for climb_lead_s ahead
                vc_up += p.climb_lead_s * ff_up
            scale = p.climb_up_m_s if vc_up >= 0 else p.climb_down_m_s
            return min(1.0, max(0.0, 0.5 + 0.5 * vc_up / scale))
        err = vc_up - v_up
        if 0 < dt <= 1.0:
            self.hover = min(0.9, max(0.1, self.hover + p.k_hover_1_s * err * dt * self.hover / G_M_S2))
        a_up = p.k_vz_1_s * err + ff_up
        tilt = max(0.5, math.cos(roll) * math.cos(pitch))
        return min(0.95, max(0.05, self.hover * (1.0 + a_up / G_M_S2) / tilt))
