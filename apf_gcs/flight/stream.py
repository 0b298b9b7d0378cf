"""The setpoint stream: when a setpoint is due, what the law asks for, how the
output stage turns it into a message, and the log row that records it.

Every accepted LOCAL_POSITION_NED may make a setpoint, on a drift-free
schedule in vehicle time at the control rate (``next_due += period``; after a
gap, from now). What it is depends on the phase: a hold (zero velocity, or a
level attitude), PX4's take-off climb, or the law's command while tracking.

Output stages (``--output``, ``--airframe``), each a small class of the
:class:`OutputStage` contract:

* :class:`VelocityOutput`: SET_POSITION_TARGET_LOCAL_NED's velocity and yaw rate;
* :class:`PaperAttitudeOutput`: the paper's eqs. 17-20 as an attitude (a tilt is a speed);
* :class:`MultirotorAttitudeOutput`: core.airframe's velocity loop on the measured velocity.

All in ENU inside; MAVLink's frames (NED, FRD) through ``core.frames`` on the way out.
"""

from __future__ import annotations

import math
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import astuple, dataclass, replace
from typing import Protocol

from apf_gcs.core import frames
from apf_gcs.core.airframe import MultirotorParams, MultirotorStage, for_law
from apf_gcs.core.fence import Fence
from apf_gcs.core.frames import Vec3
from apf_gcs.core.law import Commands, LawOutput
from apf_gcs.core.learned import SafetyNet
from apf_gcs.core.limits import CommandLimiter, SpeedLimits
from apf_gcs.core.metrics import log_row
from apf_gcs.core.obstacles import Avoidance, ObstacleField
from apf_gcs.core.shapes import translated
from apf_gcs.core.preview import TrackingLaw
from apf_gcs.mavlink.autopilots import Profile

from .actions import Action, LogRow, Say, SendAttitude, SendVelocity
from .config import FlightConfig
from .vehicle import VehicleState
from apf_gcs.core import kinds

NAN = math.nan
CLIMB_PARAMS = ("WPNAV_SPEED_UP", "WPNAV_SPEED_DN")  # ArduPilot, cm/s: what thrust 1 and 0 climb at


def multirotor_params(cfg: FlightConfig) -> MultirotorParams:
    """The multirotor stage's parameters: as configured, or the law's own defaults."""
    return cfg.multirotor or for_law(cfg.law_name, cfg.preview)


def level_attitude(t_ms: int, yaw_enu_rad: float | None) -> SendAttitude:
    """A level attitude at the current heading, thrust 0.5 (ArduPilot: hold the altitude)."""
    q = frames.euler_to_quaternion(0.0, 0.0, frames.yaw_enu_to_ned(yaw_enu_rad or 0.0))
    return SendAttitude(t_ms, q, 0.0, 0.5)


def plain_hold(output: kinds.Output, t_ms: int, v: VehicleState) -> Action:
    """A stop without a stage's own: zero velocity, or a level attitude at the heading (the hold before the
    track, whose stage is not built yet, and the velocity and the paper's attitude stages' own)."""
    if output == kinds.Output.VELOCITY:
        return SendVelocity(t_ms, (0.0, 0.0, 0.0), 0.0)
    return level_attitude(t_ms, v.yaw_enu_rad)


class OutputStage(Protocol):
    """What the stream asks of an output stage: a hold, and the law's output as a message. Each returns the
    MAVLink action and the log row's setpoint columns (``actions.SETPOINT_COLUMNS``: vx, vy, vz NED m/s, the yaw
    rate, roll, pitch, yaw NED rad, thrust; NaN where the stage sends none)."""

    def hold(self, t_ms: int, v: VehicleState) -> Action:
        """A setpoint that stops the vehicle where it is (a hold, a brake after a stall)."""
        ...

    def send(self, t_ms: int, out: LawOutput, v: VehicleState, yaw: float) -> tuple[Action, list[float]]:
        """The law's output of vehicle time ``t_ms`` (``yaw``: the heading to hold, ENU rad)."""
        ...


class VelocityOutput:
    """V_C as a velocity setpoint (the law's velocity form: eqs. 17-19's limits), within the speed limit."""

    def __init__(self, limit: CommandLimiter) -> None:
        self.limit = limit

    def hold(self, t_ms: int, v: VehicleState) -> Action:
        return plain_hold(kinds.Output.VELOCITY, t_ms, v)

    def send(self, t_ms: int, out: LawOutput, v: VehicleState, yaw: float) -> tuple[Action, list[float]]:
        sp = out.velocity
        v_enu = self.limit.cap(sp.velocity_enu_m_s)
        v_ned, rate = frames.enu_to_ned(v_enu), frames.yaw_rate_enu_to_ned(sp.yaw_rate_enu_rad_s)
        return SendVelocity(t_ms, v_ned, rate), [*v_ned, rate, NAN, NAN, NAN, NAN]


class PaperAttitudeOutput:
    """The paper's four commands as an attitude setpoint: a tilt per unit command, the yaw rate,
    and the vertical command as ArduPilot's climb-rate thrust (0.5 + 0.5 V_h).

    The AR Drone's tilt is a speed (eqs. 17-18: a full pitch flies 3.78 m/s forward, a full roll 2.88 m/s
    left), so the speed limit caps the speed the commands stand for; their acceleration is the model's own
    drag response (at most D S, about 2.5 m/s^2), not ramped."""

    def __init__(self, cfg: FlightConfig, limit: CommandLimiter) -> None:
        self.scales, self.limit = cfg.scales, limit

    def hold(self, t_ms: int, v: VehicleState) -> Action:
        return plain_hold(kinds.Output.ATTITUDE, t_ms, v)

    def send(self, t_ms: int, out: LawOutput, v: VehicleState, yaw: float) -> tuple[Action, list[float]]:
        c, s = self.limited(out.commands), self.scales
        roll, pitch = frames.tilt_flu_to_mavlink(c.roll * s.roll_angle_rad, c.pitch * s.pitch_angle_rad)
        yaw_ned = frames.yaw_enu_to_ned(yaw)
        q = frames.euler_to_quaternion(roll, pitch, yaw_ned)
        rate, thrust = frames.yaw_rate_enu_to_ned(c.yaw_rate * s.yaw_rate_rad_s), 0.5 + 0.5 * c.vertical
        return SendAttitude(t_ms, q, rate, thrust), [NAN, NAN, NAN, rate, roll, pitch, yaw_ned, thrust]

    def limited(self, c: Commands) -> Commands:
        """The commands scaled down to the speeds the limit allows (the body frame's speeds: FLU)."""
        s = self.scales
        wanted = (c.pitch * s.pitch_speed_m_s, c.roll * s.roll_speed_m_s, c.vertical * s.climb_speed_m_s)
        fwd, left, up = self.limit.cap(wanted)
        return Commands(left / s.roll_speed_m_s, fwd / s.pitch_speed_m_s, c.yaw_rate, up / s.climb_speed_m_s)


class MultirotorAttitudeOutput:
    """V_C through the multirotor stage's velocity loop; a hold brakes to V_C = 0 with it."""

    def __init__(self, cfg: FlightConfig, profile: Profile, params: dict, limit: CommandLimiter) -> None:
        self.limit = limit
        mp = multirotor_params(cfg)
        up, down = (params.get(n) for n in CLIMB_PARAMS)
        if profile.attitude_thrust == "climb-rate":
            mp = replace(mp, climb_up_m_s=up / 100.0 if up and up > 0 else mp.climb_up_m_s,
                         climb_down_m_s=down / 100.0 if down and down > 0 else mp.climb_down_m_s)
        self.stage = MultirotorStage(mp, profile.attitude_thrust, 1.0 / cfg.rate_hz)
        if math.isfinite(limit.limits.horizontal_m_s):  # the speed, and not only the command, held to it
            self.stage.speed_limit_m_s = limit.limits.horizontal_m_s
        self.scales = cfg.scales

    def hold(self, t_ms: int, v: VehicleState) -> Action:
        if v.yaw_enu_rad is None:
            return level_attitude(t_ms, None)
        sp = self.stage.step(t_ms / 1000.0, (0.0, 0.0, 0.0), v.steer_velocity_enu_m_s, v.yaw_enu_rad, 0.0)
        return SendAttitude(t_ms, sp.q_wxyz, 0.0, sp.thrust)

    def send(self, t_ms: int, out: LawOutput, v: VehicleState, yaw: float) -> tuple[Action, list[float]]:
        c, t_s = out.commands, t_ms / 1000.0
        v_cmd = self.limit.cap(out.v_cmd_enu_m_s)
        # a command held to the speed limit is followed on its own derivative, not the law's acceleration
        accel_ff = out.accel_ff_enu_m_s2 if v_cmd == out.v_cmd_enu_m_s else None
        a = self.stage.step(t_s, v_cmd, v.steer_velocity_enu_m_s, yaw, c.yaw_rate * self.scales.yaw_rate_rad_s,
                            accel_ff)
        return SendAttitude(t_ms, a.q_wxyz, a.yaw_rate_rad_s, a.thrust), [
            NAN, NAN, NAN, a.yaw_rate_rad_s, a.roll_rad, a.pitch_rad, a.yaw_rad, a.thrust]


def output_for(cfg: FlightConfig, profile: Profile, params: dict, limit: CommandLimiter) -> OutputStage:
    if cfg.output == kinds.Output.VELOCITY:
        return VelocityOutput(limit)
    if cfg.airframe_for == kinds.Airframe.MULTIROTOR:
        return MultirotorAttitudeOutput(cfg, profile, params, limit)
    return PaperAttitudeOutput(cfg, limit)


# the bundled AR Drone's own limits (ardrone-model.md): its largest horizontal speed (a full pitch and roll,
# hypot(3.78, 2.88)) and climb rate; no ramp: its speed follows a command through its drag (a first-order lag
# of 1.5-2.2 s), so a step of V_T is never more than D dV of acceleration, and ramping it only adds lag (the
# rectangle flew 0.249 m RMS with its feed-forward ramped at 2.5 m/s^2, 0.196 without)
ARDRONE_LIMITS = SpeedLimits(4.75, 0.885, 0.885, math.inf)
# a vehicle of --connect that did not answer the parameter reads: a cautious multirotor's
FALLBACK_LIMITS = SpeedLimits(5.0, 2.5, 1.5, 2.5)
INDOOR_LIMITS = SpeedLimits(2.0, 1.0, 1.0, 2.5)  # --vehicle-pose: a room, not a field


def speed_limits(cfg: FlightConfig, profile: Profile, params: dict) -> tuple[SpeedLimits, str]:
    """The flight's speed limits and where they came from: each as given (--max-speed, --max-vertical-speed,
    --max-accel), else the vehicle's own (the bundled AR Drone's model; an autopilot's navigation
    parameters, read at start), no faster indoors (--vehicle-pose) than INDOOR_LIMITS."""
    if cfg.bundled_sim:
        own, source = ARDRONE_LIMITS, "the AR Drone model's"
    else:
        read = profile.navigation_limits(params)
        own = SpeedLimits(*(r if r is not None else f for r, f in zip(read, astuple(FALLBACK_LIMITS), strict=True)))
        names = [n for n, r in zip(profile.limit_params, read, strict=True) if r is not None]
        source = f"the autopilot's {', '.join(names)}" if names else "a cautious default (the autopilot's unread)"
        if len(names) < len(read) and names:
            source += " (the rest a cautious default)"
    if cfg.indoor:
        own = SpeedLimits(*(min(a, b) for a, b in zip(astuple(own), astuple(INDOOR_LIMITS), strict=True)))
        source += ", held to an indoor flight's"
    given = (cfg.max_speed_m_s, cfg.max_vertical_m_s, cfg.max_vertical_m_s, cfg.max_accel_m_s2)
    if any(g is not None for g in given):
        source += "; as given where given"
    return SpeedLimits(*(g if g is not None else o for g, o in zip(given, astuple(own), strict=True))), source


@dataclass
class Clearances:
    """What the obstacles' field and filter did in one flight: the vehicle's smallest clearance (its
    distance to the nearest margin, m; < 0 inside one), the time it spent inside a margin (vehicle s),
    the setpoints the filter changed, and the largest pad the estimate's accuracy added to the margins (m)."""

    min_clearance_m: float = math.inf
    inside_margin_s: float = 0.0
    filtered_setpoints: int = 0
    setpoints: int = 0
    max_pad_m: float = 0.0
    _last_t_s: float | None = None

    def add(self, t_s: float, a: Avoidance, pad_m: float = 0.0) -> None:
        if a.clearance_m < 0 and self._last_t_s is not None and 0 < t_s - self._last_t_s <= 1.0:
            self.inside_margin_s += t_s - self._last_t_s
        self._last_t_s = t_s
        self.min_clearance_m = min(self.min_clearance_m, a.clearance_m)
        self.setpoints += 1
        self.filtered_setpoints += any(abs(c) > 1e-9 for c in a.filtered_enu_m_s)
        self.max_pad_m = max(self.max_pad_m, pad_m)

    def summary(self) -> dict:
        return {"min_clearance_m": self.min_clearance_m, "inside_margin_s": round(self.inside_margin_s, 3),
                "filtered_setpoints": self.filtered_setpoints, "setpoints": self.setpoints,
                "max_pad_m": round(self.max_pad_m, 3)}


class SetpointStream:
    """The schedule, the law and the output stage of one flight; what it makes goes to ``emit``."""

    def __init__(self, cfg: FlightConfig, v: VehicleState, emit: Callable[[Action], None], stats: Counter) -> None:
        self.cfg, self.v, self.emit, self.stats = cfg, v, emit, stats
        self._due_ms: float | None = None
        self.output: OutputStage | None = None  # from tracking on
        self.law: TrackingLaw | None = None
        self.net: SafetyNet | None = None  # a learned policy's (--law learned:MODEL)
        self._field: ObstacleField | None = None  # the mission's obstacles (None: it has none)
        self.mission_origin_enu_m: Vec3 = (0.0, 0.0, 0.0)  # where they are placed about (TargetSample's)
        self.mission_obstacles = cfg.obstacles  # the mission's obstacles in this flight's frame
        self.last_error_m = math.nan
        self.obstacles = Clearances()
        # the safety filter's reaction time while the vehicle is within an obstacle's reach (the schedule judges
        # the gaps there by it), else None
        self.near_bound_s: float | None = None
        self.loop_hz = 0.0
        self._ticks_ms: deque[int] = deque(maxlen=21)
        self.limiter: CommandLimiter | None = None  # from tracking on
        self.limits_source = ""

    def due(self) -> int | None:
        """The vehicle time of a position that calls for a setpoint now, or None (too soon, or none)."""
        t_ms = self.v.time_boot_ms
        if t_ms is None:
            return None
        period_ms = 1000.0 / self.cfg.rate_hz
        due = self._due_ms
        if due is not None and t_ms + 0.25 * period_ms < due:
            return None  # faster than our rate
        due = (due if due is not None else t_ms) + period_ms
        self._due_ms = due if due >= t_ms else t_ms + period_ms  # after a gap: from now
        return t_ms

    def restart(self) -> None:
        """The schedule starts again from the next position."""
        self._due_ms = None

    def start_tracking(self, profile: Profile, fence: Fence | None, t_ms: int) -> None:
        limits, self.limits_source = speed_limits(self.cfg, profile, self.v.params)
        self.emit(Say(f"limits: {limits.describe()} ({self.limits_source})"))
        self.limiter = CommandLimiter(limits)
        self.limiter.reset(t_ms / 1000.0, self.v.velocity_enu_m_s)  # the ramp starts from how it flies now
        self.output = output_for(self.cfg, profile, self.v.params, self.limiter)
        field = ObstacleField(self.cfg.obstacles, self.cfg.avoid_params) if self.cfg.obstacles else None
        self.net = SafetyNet(self.cfg.policy) if self.cfg.policy is not None else None
        self.law = TrackingLaw(self.cfg.law_name, self.cfg.law, self.cfg.preview, self.cfg.scales, fence, field,
                               self.net)
        self._field = field

    def _place_mission_obstacles(self, origin_enu_m: Vec3) -> None:
        """The mission's obstacles about the mission frame's origin in this flight's frame (a formation's
        vehicle flies about its own home), moved once it is known."""
        if origin_enu_m == self.mission_origin_enu_m or not self.cfg.obstacles:
            return
        self.mission_origin_enu_m = origin_enu_m
        self.mission_obstacles = tuple(translated(ob, origin_enu_m) for ob in self.cfg.obstacles)
        if self._field is not None and self.law is not None:
            self._field = self._field.with_obstacles(self.mission_obstacles)
            self.law.set_obstacles(self._field)

    def _with_others(self, others: tuple) -> None:
        """A sample's moving obstacles (a formation's other vehicles) join the mission's for this period."""
        assert self.law is not None
        if not others and self.law.obstacles is self._field:
            return
        if self._field is None:
            self._field = ObstacleField((), self.cfg.avoid_params)
        self.law.set_obstacles(self._field.with_others(others) if others else self._field)

    # --- what goes out -----------------------------------------------------------------
    def hold(self, t_ms: int) -> None:
        """A stop: zero velocity, or a level attitude holding altitude (a multirotor brakes)."""
        self.emit(self.output.hold(t_ms, self.v) if self.output is not None
                  else plain_hold(self.cfg.output, t_ms, self.v))
        self.stats["hold_setpoints"] += 1
        if self.limiter is not None:  # what comes after a stop ramps from how the vehicle flies then
            self.limiter.reset(t_ms / 1000.0, self.v.velocity_enu_m_s)

    def held_for_stale_attitude(self, t_ms: int) -> bool:
        """Without a yaw of this moment (eq. 15 needs it) a hold goes out instead, counted; True if it did."""
        if attitude_fresh(self.v, t_ms, self.cfg.link_timeout_s):
            return False
        self.stats["stale_attitude_holds"] += 1
        self.hold(t_ms)
        return True

    def climb(self, t_ms: int, alt_m: float, xy: tuple[float, float]) -> None:
        """PX4's take-off: a capped proportional climb to ``alt_m``, holding x, y."""
        p = self.v.position_enu_m
        if p is None:
            return
        up = max(-0.5, min(1.0, 1.0 * (alt_m - p[2])))
        e = max(-0.5, min(0.5, 0.5 * (xy[0] - p[0])))
        n = max(-0.5, min(0.5, 0.5 * (xy[1] - p[1])))
        self.emit(SendVelocity(t_ms, frames.enu_to_ned((e, n, up)), 0.0))
        self.stats["climb_setpoints"] += 1

    def track(self, t_ms: int, mission_t_s: float, sample, lookahead) -> LawOutput:
        """The law on this target sample, its setpoint and its log row."""
        assert self.law is not None and self.output is not None
        v = self.v
        pos, yaw = v.position_enu_m, v.yaw_enu_rad
        assert pos is not None and yaw is not None
        t_s = t_ms / 1000.0
        self._place_mission_obstacles(sample.mission_origin_enu_m)
        pad_m = 0.0
        if self._field is not None:  # the estimate's uncertainty grows the margins, this period
            pad_m = self._field.pad_m = self._field.params.pad_m(v.horiz_accuracy_m)
        self._with_others(sample.others)
        assert self.limiter is not None
        v_target = self.limiter.feed_forward(t_s, sample.velocity_enu_m_s)  # V_T, ramped
        out, outside = self.law(t_s, pos, v.steer_velocity_enu_m_s, yaw, sample.position_enu_m, v_target,
                                (lambda dt: lookahead(t_s, dt)) if lookahead else None)
        if self.law.fence is not None:
            self.stats["target_outside_fence"] += outside  # tracked at the fence's edge
        action, sent = self.output.send(t_ms, out, v, yaw)
        self.emit(action)
        self.stats["setpoints"] += 1
        row = log_row(mission_t_s, sample.position_enu_m, sample.velocity_enu_m_s, pos, v.velocity_enu_m_s, yaw, out)
        self.emit(LogRow(row + [t_ms] + sent, v.position_rx_s))
        self.last_error_m = row[-1]
        if out.avoidance is not None:
            self.obstacles.add(t_s, out.avoidance, pad_m if self.mission_obstacles else 0.0)
        near = self._field is not None and out.avoidance is not None and (
            out.avoidance.clearance_m - pad_m < self._field.params.influence_m)
        self.near_bound_s = self._field.params.react_s if near and self._field is not None else None
        self._ticks_ms.append(t_ms)
        if len(self._ticks_ms) > 1 and self._ticks_ms[-1] > self._ticks_ms[0]:
            self.loop_hz = (len(self._ticks_ms) - 1) / ((self._ticks_ms[-1] - self._ticks_ms[0]) / 1000.0)
        return out


def attitude_fresh(v: VehicleState, t_ms: int, link_timeout_s: float) -> bool:
    """A yaw of this moment for eq. 15. Staleness is judged on the vehicle's clock, since a backlog
    read after a stall of ours interleaves the two streams; a stream that really went quiet is the
    link check's verdict, on the wall clock."""
    return (v.position_enu_m is not None and v.yaw_enu_rad is not None and v.attitude_time_boot_ms is not None
            and abs(t_ms - v.attitude_time_boot_ms) <= 1000.0 * link_timeout_s)
