"""What the vehicle has shown: one state, fed by the telemetry events of its
system, that the flight and ``--check`` both read.

It pins the autopilot's component (the first HEARTBEAT of an autopilot, or the
one ``--target-compid`` names; a ground station's, a companion computer's, a
gimbal's or a camera's never count), and keeps the newest of everything, in
the world frame ENU. Positions pass the outlier filters first: a sample that
is not finite, older than the last, or from a clock that jumped is rejected and
counted. A step of the estimate that its velocity cannot explain
(``core.estimate.JumpDetector``) is held back one sample: alone it is an
outlier (rejected, counted); confirmed by the next it is a jump, recorded in
``jumps``, and once ``rereference`` is set (in flight, on the autopilot's own
position) its offset is taken out of every position after it, so that the
flight's frame (its target, mission and fence) stays where it was about the
vehicle.
"""

from __future__ import annotations

import enum
import math
from collections import Counter, deque
from dataclasses import dataclass, field

from apf_gcs.core import frames
from apf_gcs.core.airframe import VelocityBlend
from apf_gcs.core.estimate import JumpDetector
from apf_gcs.core.frames import Vec3
from apf_gcs.mavlink import telemetry as tm
from apf_gcs.mavlink.autopilots import version_text
from apf_gcs.mavlink.dialect import mavlink

MAX_PARAMS = 2000  # PARAM_VALUEs kept (ArduCopter has about 1,300 parameters)
NOT_AUTOPILOTS = {mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER}
MAV_STATE_NAMES = {k: v.name.removeprefix("MAV_STATE_") for k, v in mavlink.enums["MAV_STATE"].items()}


@dataclass(frozen=True, slots=True)
class Gate:
    """One thing the vehicle must show before a flight asks for a mode (``VehicleState.gates``): ``item`` and
    ``shown`` are --check's row; ``ok`` None: not reported, which stops nothing; ``wanted``: what the flight's
    Ready phase says it waits for."""

    item: str
    ok: bool | None
    shown: str
    wanted: str


class Seen(enum.Enum):
    """What an event changed, for whoever reacts to it."""

    NOTHING = "nothing"
    HEARTBEAT = "heartbeat"  # the autopilot's, accepted
    POSITION = "position"  # a LOCAL_POSITION_NED, accepted
    ACK = "ack"
    HOME = "home"
    STATUSTEXT = "statustext"
    BATTERY = "battery"
    FENCE_BREACH = "fence breach"  # the autopilot's own fence: a new breach
    ESTIMATOR_RESET = "estimator reset"  # its estimator's reset counter stepped (PX4's ODOMETRY)
    PARAM = "param"
    OTHER = "other"


@dataclass
class VehicleState:
    """What the vehicle has shown us, newest first (ENU, SI)."""

    speedup: float = 1.0  # the vehicle's clock over the wall's (the time-jump filter)
    wanted_compid: int | None = None  # --target-compid
    velocity_blend_s: float = 0.3
    stats: Counter = field(default_factory=Counter)
    compid: int | None = None
    autopilot: int | None = None
    heartbeat: tm.Heartbeat | None = None
    mode: int | None = None
    armed: bool = False
    system_status: int | None = None
    prearm_ok: bool | None = None  # None: no SYS_STATUS yet
    battery_pct: float = -1.0  # the charge left, 0..100 (-1: not reported)
    battery_v: float = math.nan
    estimator_ok: bool | None = None  # None: the vehicle sends no estimator status
    horiz_accuracy_m: float = math.nan  # the estimator's own horizontal accuracy, m (NaN: not reported)
    estimator_resets: int | None = None  # its reset counter, as last sent (None: not sent)
    landed_state: int = 0
    time_boot_ms: int | None = None  # of the newest accepted LOCAL_POSITION_NED
    position_enu_m: Vec3 | None = None
    velocity_enu_m_s: Vec3 = (0.0, 0.0, 0.0)  # as reported (logged)
    steer_velocity_enu_m_s: Vec3 = (0.0, 0.0, 0.0)  # what the velocity loops close on: VelocityBlend
    position_rx_s: float = -math.inf
    yaw_enu_rad: float | None = None
    tilt_rad: tuple[float, float] = (math.nan, math.nan)  # MAVLink's roll and pitch (FRD in NED), for the view
    attitude_rx_s: float = -math.inf
    attitude_time_boot_ms: int | None = None  # the vehicle's time of the yaw in hand
    home: tm.HomePosition | None = None
    version: str | None = None  # the autopilot's, from AUTOPILOT_VERSION
    statustext: deque = field(default_factory=lambda: deque(maxlen=10))  # (rx_s, text), newest last
    prearm_text: str = ""  # the newest STATUSTEXT about a pre-arm check
    params: dict = field(default_factory=dict)
    fence_status: tm.FenceStatus | None = None  # the autopilot's own fence, if it reports one
    last_ack: tm.CommandAck | None = None
    rereference: bool = False  # take the estimate's jumps out of its positions (the flight sets it when airborne)
    frame_offset_enu_m: Vec3 = (0.0, 0.0, 0.0)  # the jumps taken out so far (what the estimate reads less this)
    # (time_boot_ms, offset ENU m, taken out?) of the newest jumps (stats' estimate_jumps counts them all)
    jumps: deque = field(default_factory=lambda: deque(maxlen=50))

    def __post_init__(self) -> None:
        self._blend = VelocityBlend(self.velocity_blend_s)
        self._jumps = JumpDetector()

    @property
    def last_text(self) -> str:
        return self.statustext[-1][1] if self.statustext else ""

    def update(self, ev: tm.Event, compid: int, now: float) -> Seen:
        """One decoded message of the vehicle's system, and when it arrived."""
        if isinstance(ev, tm.Heartbeat):
            return self._heartbeat(ev, compid)
        if compid != self.compid:
            self.stats["ignored_other_component"] += 1
            return Seen.NOTHING
        if isinstance(ev, tm.LocalPosition):
            return self._position(ev, now)
        if isinstance(ev, tm.Attitude):
            if not math.isfinite(ev.yaw_ned_rad):
                self.stats["rejected_attitude"] += 1
                return Seen.NOTHING
            self.yaw_enu_rad = frames.yaw_ned_to_enu(ev.yaw_ned_rad)
            self.tilt_rad = (ev.roll_rad, ev.pitch_rad)
            self.attitude_rx_s, self.attitude_time_boot_ms = now, ev.time_boot_ms
        elif isinstance(ev, tm.SysStatus):
            self.prearm_ok = ev.prearm_ok
            self.battery_v = ev.battery_v
            if ev.battery_pct >= 0 or self.battery_pct < 0:
                self.battery_pct = ev.battery_pct
            return Seen.BATTERY
        elif isinstance(ev, tm.Battery):
            if ev.remaining_pct >= 0:
                self.battery_pct = ev.remaining_pct
            return Seen.BATTERY
        elif isinstance(ev, tm.EstimatorStatus):
            self.estimator_ok = ev.position_ok
            accuracy = ev.horiz_accuracy_m
            if accuracy is not None and math.isfinite(accuracy) and accuracy >= 0:
                self.horiz_accuracy_m = accuracy
            elif accuracy is not None:
                self.stats["rejected_accuracy"] += 1  # the last good one is kept
        elif isinstance(ev, tm.LandedState):
            self.landed_state = ev.landed_state
        elif isinstance(ev, tm.EstimatorResets):
            counted, self.estimator_resets = self.estimator_resets, ev.count
            if counted is not None and ev.count != counted:
                self.stats["estimator_resets"] += (ev.count - counted) % 256
                return Seen.ESTIMATOR_RESET
        elif isinstance(ev, tm.StatusText):
            self.statustext.append((now, ev.text))
            if "prearm" in ev.text.lower().replace("-", ""):
                self.prearm_text = ev.text
            return Seen.STATUSTEXT
        elif isinstance(ev, tm.FenceStatus):
            before, self.fence_status = self.fence_status, ev
            if ev.breached and (before is None or not before.breached or ev.breach_count > before.breach_count):
                return Seen.FENCE_BREACH
        elif isinstance(ev, tm.CommandAck):
            self.last_ack = ev
            return Seen.ACK
        elif isinstance(ev, tm.HomePosition):
            self.home = ev
            return Seen.HOME
        elif isinstance(ev, tm.AutopilotVersion):
            self.version = version_text(ev.flight_sw_version)
        elif isinstance(ev, tm.ParamValue):
            if ev.name in self.params or len(self.params) < MAX_PARAMS:  # bounded: names come off the wire
                self.params[ev.name] = ev.value_of(self.autopilot)
                return Seen.PARAM
            self.stats["params_not_kept"] += 1
        return Seen.OTHER

    def _heartbeat(self, hb: tm.Heartbeat, compid: int) -> Seen:
        if hb.mav_type in NOT_AUTOPILOTS or hb.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
            self.stats["ignored_heartbeats"] += 1
            return Seen.NOTHING  # a ground station, a companion, a gimbal, a camera: not the autopilot
        if self.compid is None:
            if self.wanted_compid is not None and compid != self.wanted_compid:
                self.stats["ignored_heartbeats"] += 1
                return Seen.NOTHING
            self.compid, self.autopilot = compid, hb.autopilot
        elif compid != self.compid:
            self.stats["ignored_heartbeats"] += 1
            return Seen.NOTHING
        self.heartbeat = hb
        self.mode, self.armed, self.system_status = hb.custom_mode, hb.armed, hb.system_status
        return Seen.HEARTBEAT

    def _position(self, ev: tm.LocalPosition, now: float) -> Seen:
        if not all(math.isfinite(x) for x in (*ev.position_ned_m, *ev.velocity_ned_m_s)):
            self.stats["rejected_position_non_finite"] += 1
            return Seen.NOTHING
        raw = frames.ned_to_enu(ev.position_ned_m)
        if self.time_boot_ms is not None:
            dt_s = (ev.time_boot_ms - self.time_boot_ms) / 1000.0
            if dt_s <= 0:
                self.stats["rejected_position_old"] += 1
                return Seen.NOTHING
            # a jump of the vehicle's clock far beyond what the wall clock allows
            if dt_s > (now - self.position_rx_s) * self.speedup * 3.0 + 1.0:
                self.stats["rejected_position_time_jump"] += 1
                return Seen.NOTHING
        velocity = frames.ned_to_enu(ev.velocity_ned_m_s)
        accepted, jump = self._jumps.add(ev.time_boot_ms / 1000.0, raw, velocity)
        if not accepted:
            self.stats["rejected_position_jump"] += 1  # off the track: an outlier, unless the next confirms it
            return Seen.NOTHING
        if jump is not None:
            self.stats["estimate_jumps"] += 1
            self.jumps.append((ev.time_boot_ms, jump, self.rereference))
            if self.rereference:
                o = self.frame_offset_enu_m
                self.frame_offset_enu_m = (o[0] + jump[0], o[1] + jump[1], o[2] + jump[2])
        o = self.frame_offset_enu_m
        pos = (raw[0] - o[0], raw[1] - o[1], raw[2] - o[2])
        self.time_boot_ms = ev.time_boot_ms
        self.position_enu_m = pos
        self.velocity_enu_m_s = velocity
        self.steer_velocity_enu_m_s = self._blend.add(ev.time_boot_ms / 1000.0, pos, self.velocity_enu_m_s)
        self.position_rx_s = now
        self.stats["positions"] += 1
        return Seen.POSITION

    def gates(self, now: float, fresh_wall_s: float, estimator: str) -> list[Gate]:
        """Its readiness as shown so far: the system status, the pre-arm checks, a fresh position estimate (one
        within ``fresh_wall_s``), the estimator's own word (``estimator``: the message that carries it). The
        flight's Ready phase and ``--check`` both judge these."""
        standby = self.system_status == mavlink.MAV_STATE_STANDBY
        status = MAV_STATE_NAMES.get(self.system_status, str(self.system_status))
        why = f": {self.prearm_text}" if self.prearm_text else ""
        fresh = now - self.position_rx_s <= fresh_wall_s
        est = self.estimator_ok
        said = {True: f"absolute horizontal position ({estimator})", False: f"no absolute position ({estimator})",
                None: f"{estimator} not sent"}[est]
        return [
            Gate("system status", standby, status + ("" if standby else " (STANDBY needed)"),
                 f"system status STANDBY (now {status})"),
            Gate("pre-arm checks", bool(self.prearm_ok), {True: "passed (SYS_STATUS)", False: "failing (SYS_STATUS)"
                 + why, None: "no SYS_STATUS"}[self.prearm_ok], "the pre-arm checks (SYS_STATUS)"),
            Gate("position estimate", fresh, "LOCAL_POSITION_NED flowing" if fresh else "no LOCAL_POSITION_NED",
                 "a position estimate (LOCAL_POSITION_NED)"),
            Gate("estimator", est, said, f"the estimator's position ({estimator})"),
        ]

    def recent_text(self, now: float, within_wall_s: float) -> str:
        """What the vehicle said lately (STATUSTEXT), to explain a refusal."""
        return "; ".join(text for t, text in self.statustext if now - t <= within_wall_s)
