"""The tracking flight as a pure state machine.

No sockets, no asyncio, no clock reads: the adapter (``session.py``) feeds it
what the vehicle says (``telemetry`` events) with the monotonic time they
arrived, calls :meth:`Flight.tick` a few dozen times a second, and carries out
the actions it leaves in :attr:`Flight.outbox` (commands, setpoints, GCS
heartbeats, log rows, messages for the user). The same machine flies the live
flight and the in-process tests, where a fake vehicle and a fake clock drive
it at any speed.

It trusts only what the vehicle shows:

1. **Connect**: the first HEARTBEAT of an autopilot component of the vehicle's
   system pins that component and chooses the autopilot profile.
2. **Configure**: telemetry rates (MAV_CMD_SET_MESSAGE_INTERVAL) and the home
   position. These are optional: a refusal is a warning.
3. **Ready**: system_status STANDBY, the pre-arm bit of SYS_STATUS, a position
   estimate (LOCAL_POSITION_NED flowing; EKF_STATUS_REPORT or ESTIMATOR_STATUS
   where the vehicle sends one) and an ATTITUDE, within ``ready_timeout_s``.
4. **Mode**: PX4 first streams setpoints (it takes OFFBOARD only then). The
   mode change is confirmed from the HEARTBEAT, never from the ACK, within
   ``mode_timeout_s``, and asked again if it did not happen. From then on any
   other mode is someone else taking over (exit 5).
5. **Arm**, in the confirmed mode only. A refusal that the vehicle's
   STATUSTEXT calls temporary ("Need Position Estimate", "waiting for ...")
   is retried until the readiness deadline; any other is fatal (exit 4).
6. **Take off**: ArduPilot's MAV_CMD_NAV_TAKEOFF, or PX4's offboard climb.
7. **Track**: every LOCAL_POSITION_NED becomes a setpoint at once, on a
   drift-free schedule in vehicle time.
8. **End**: stop setpoints, then the hold or land mode, confirmed from the
   HEARTBEAT (land: until the vehicle disarms).

Time: vehicle time is LOCAL_POSITION_NED's ``time_boot_ms``; timeouts are
given in vehicle seconds and run on the wall clock divided by ``speedup``
(never shorter than WALL_FLOOR_S of wall time, so a loaded machine that
stalls for a moment is not a lost link). The GCS HEARTBEAT goes out once a
second of vehicle time.
"""

from __future__ import annotations

import enum
import math
from collections import Counter, deque
from dataclasses import dataclass, field, replace

from . import frames
from . import telemetry as tm
from .autopilots import ARDUPILOT, PROFILES, Profile, autopilot_name, is_temporary, profile_for, version_text
from .errors import (ApfError, CommandRejected, ConfigError, Interrupted, LinkTimeout, PilotTookOver, TakeoffFailed,
                     TargetLost, VehicleNotReady)
from .airframe import MultirotorParams, MultirotorStage, VelocityBlend, for_law
from .fence import Fence
from .frames import Vec3
from .law import LawOutput, LawParams, VehicleScales
from .preview import PreviewParams, TrackingLaw
from .link import mavlink
from .metrics import log_row

# the setpoint sent, as the message carries it (MAVLink's frames: NED, FRD): velocity output
# fills the first four, attitude output the last five (NaN where a mode has no such field)
SETPOINT_COLUMNS = ("sp_vn_m_s", "sp_ve_m_s", "sp_vd_m_s", "sp_yaw_rate_frd_rad_s",
                    "sp_roll_frd_rad", "sp_pitch_frd_rad", "sp_yaw_ned_rad", "sp_thrust")
WALL_FLOOR_S = 0.5  # no wall-clock timeout is shorter: a loaded machine stalls that long
MAX_SPEED_M_S = 30.0  # a vehicle position implying more than this is a bad sample
MAX_RATE_RAD_S = 10.0

MAV_STATE_NAMES = {k: v.name for k, v in mavlink.enums["MAV_STATE"].items()}
MAV_RESULT_NAMES = {k: v.name for k, v in mavlink.enums["MAV_RESULT"].items()}


def wall_timeout_s(vehicle_s: float, speedup: float) -> float:
    """A timeout given in vehicle seconds, as wall seconds at ``speedup``, never
    below WALL_FLOOR_S (or the vehicle time itself, if that is shorter)."""
    return max(vehicle_s / max(speedup, 1e-3), min(vehicle_s, WALL_FLOOR_S))


def result_name(result: int | None) -> str:
    return MAV_RESULT_NAMES.get(result, str(result)) if result is not None else "no result"


@dataclass(frozen=True)
class FlightConfig:
    """Everything the flight needs to know; times in vehicle seconds unless named _wall."""

    law: LawParams = LawParams()
    scales: VehicleScales = VehicleScales()
    law_name: str = "paper"  # paper (eqs. 11-20) | preview (preview.py)
    preview: PreviewParams = PreviewParams()
    output: str = "velocity"  # velocity | attitude
    airframe: str = "auto"  # ardrone | multirotor | auto: see Flight.airframe
    multirotor: MultirotorParams | None = None  # None: the defaults, with the law's own K_v
    bundled_sim: bool = False  # the vehicle is the bundled apf-sim AR Drone (auto airframe: ardrone)
    rate_hz: float = 20.0
    takeoff_alt_m: float = 0.5
    end_action: str = "hold"  # hold | land
    vehicle_sysid: int = 1
    vehicle_compid: int | None = None  # the autopilot's component; None: the first autopilot heartbeat's
    autopilot: str = "auto"  # auto | ardupilot | px4
    duration_s: float | None = None  # of tracking; None: the target's own, or until stopped
    speedup: float = 1.0  # the vehicle's time over wall time
    heartbeat_timeout_s: float = 10.0  # wall: no vehicle at all
    ready_timeout_s: float = 120.0  # boot, EKF, pre-arm, arming retries
    mode_timeout_s: float = 3.0  # a mode change to show in the HEARTBEAT
    link_timeout_s: float = 2.0  # no LOCAL_POSITION_NED or ATTITUDE for this long: link lost
    target_timeout_s: float = 1.0
    target_lost_end_s: float = 10.0
    prestream_s: float = 1.0  # PX4: setpoints streamed before OFFBOARD is asked for
    command_attempts: int = 6  # sends of one command before giving up (timeouts grow 1.5x); before
    # take-off: until ready_timeout_s
    fence: Fence | None = None  # about the take-off point; the target is kept inside it
    velocity_blend_s: float = 0.3  # airframe.VelocityBlend's tau (0: the reported velocity as it is)


class Phase(enum.Enum):
    CONNECTING = "connecting"
    CONFIGURING = "asking for telemetry"
    READYING = "getting ready"
    PRESTREAMING = "streaming setpoints"
    SWITCHING = "switching mode"
    ARMING = "arming"
    TAKING_OFF = "taking off"
    TRACKING = "tracking"
    HOLDING = "holding"
    LANDING = "landing"
    DONE = "done"


LINK_WATCHED = (Phase.PRESTREAMING, Phase.SWITCHING, Phase.ARMING, Phase.TAKING_OFF, Phase.TRACKING)
MAX_PARAMS = 2000  # PARAM_VALUEs kept (ArduCopter has about 1,300 parameters)
SETUP_PHASES = (Phase.PRESTREAMING, Phase.SWITCHING, Phase.ARMING, Phase.TAKING_OFF)  # commands retried to the deadline


# --- actions: what the adapter carries out -------------------------------------------

@dataclass(frozen=True, slots=True)
class SendCommand:
    name: str
    command: int
    params: tuple[float, ...]
    confirmation: int  # 0 for the first send, then 1, 2, ...


@dataclass(frozen=True, slots=True)
class SendVelocity:
    time_boot_ms: int
    velocity_ned_m_s: Vec3
    yaw_rate_ned_rad_s: float


@dataclass(frozen=True, slots=True)
class SendAttitude:
    time_boot_ms: int
    q_wxyz: tuple[float, float, float, float]
    body_yaw_rate_rad_s: float  # FRD, clockwise positive
    thrust: float


@dataclass(frozen=True, slots=True)
class SendHeartbeat:
    pass


@dataclass(frozen=True, slots=True)
class SendParamRead:
    name: str  # PARAM_REQUEST_READ by name; the answer is a PARAM_VALUE


@dataclass(frozen=True, slots=True)
class LogRow:
    values: list[float]  # LOG_COLUMNS, vehicle_time_ms, then SETPOINT_COLUMNS
    rx_mono_s: float  # when the position that made it arrived


@dataclass(frozen=True, slots=True)
class Say:
    text: str  # one line for the user
    warning: bool = False  # warnings are shown even with --quiet


Action = SendCommand | SendVelocity | SendAttitude | SendHeartbeat | SendParamRead | LogRow | Say


@dataclass(frozen=True)
class Outcome:
    reason: str  # "mission complete", "interrupted", "target lost", "link lost", ...
    error: ApfError | None  # what ended it, if it was not a plain completion

    @property
    def exit_code(self) -> int:
        return 0 if self.error is None else self.error.exit_code


class _Call:
    """One command in flight: sent, waiting for its COMMAND_ACK, re-sent on a timeout.

    Each wait is 1.5 times the one before (at most MAX_BACKOFF times the first). It gives
    up after ``attempts`` sends, and, with ``give_up_s`` (wall), not before that moment
    either: the commands before take-off are retried until the readiness deadline, so
    that a lossy link delays the start but does not end it.
    """

    MAX_BACKOFF = 2.0  # a resend at least every two timeouts: enough sends before the deadline at 40 % loss

    def __init__(self, name: str, command: int, params: tuple[float, ...], timeout_s: float, attempts: int,
                 give_up_s: float | None = None) -> None:
        self.name, self.command, self.params = name, command, params
        self.timeout_s, self.attempts, self.give_up_s = timeout_s, attempts, give_up_s
        self.sent = 0
        self.deadline = -math.inf
        self.result: int | None = None

    def _exhausted(self, now: float) -> bool:
        return self.sent >= self.attempts and (self.give_up_s is None or now >= self.give_up_s)

    def next_send(self, now: float) -> SendCommand | None:
        """The (re)send that is due now, if any."""
        if self.result is not None or now < self.deadline or self._exhausted(now):
            return None
        self.deadline = now + self.timeout_s * min(self.MAX_BACKOFF, 1.5 ** self.sent)
        self.sent += 1
        return SendCommand(self.name, self.command, self.params, min(self.sent - 1, 255))

    def timed_out(self, now: float) -> bool:
        return self.result is None and now >= self.deadline and self._exhausted(now)

    @property
    def waited_s(self) -> float:
        return sum(self.timeout_s * min(self.MAX_BACKOFF, 1.5 ** k) for k in range(self.sent))


@dataclass
class VehicleState:
    """What the vehicle has shown us, newest first."""

    compid: int | None = None
    autopilot: int | None = None
    mode: int | None = None
    armed: bool = False
    system_status: int | None = None
    prearm_ok: bool = False
    estimator_ok: bool | None = None  # None: the vehicle sends no estimator status
    landed_state: int = 0
    time_boot_ms: int | None = None  # of the newest accepted LOCAL_POSITION_NED
    position_enu_m: Vec3 | None = None
    velocity_enu_m_s: Vec3 = (0.0, 0.0, 0.0)  # as reported (logged)
    steer_velocity_enu_m_s: Vec3 = (0.0, 0.0, 0.0)  # what the velocity loops close on: airframe.VelocityBlend
    position_rx_s: float = -math.inf
    yaw_enu_rad: float | None = None
    attitude_rx_s: float = -math.inf
    attitude_time_boot_ms: int | None = None  # the vehicle's time of the yaw in hand
    home: tuple[float, float, float] | None = None
    version: str | None = None  # the autopilot's, from AUTOPILOT_VERSION
    statustext: deque = field(default_factory=lambda: deque(maxlen=10))  # (rx_s, text), newest last
    params: dict = field(default_factory=dict)


class Flight:
    """One flight, from the first heartbeat to the end action."""

    def __init__(self, cfg: FlightConfig, target, trajectory_duration_s: float | None = None) -> None:
        self.cfg, self.target = cfg, target
        self.duration_s = cfg.duration_s if cfg.duration_s is not None else (
            trajectory_duration_s if trajectory_duration_s is not None else math.inf)
        self.v = VehicleState()
        self.profile: Profile | None = PROFILES.get(cfg.autopilot)
        self.phase = Phase.CONNECTING
        self.detail = ""  # what the phase waits for, for the status line
        self.outbox: list[Action] = []
        self.stats: Counter[str] = Counter()
        self.outcome: Outcome | None = None
        self.airborne = False
        self.stop_requested = False
        self.last_error_m = math.nan
        self.loop_hz = 0.0
        self._phase_s = 0.0  # when the phase began (wall)
        self._deadline_s = math.inf  # of the phase's wait (wall)
        self._call: _Call | None = None
        self._takeoff_z0_m: float | None = None
        self.fence: Fence | None = None
        self._refusal_wait_s: float | None = None
        self._config_queue: list[tuple[str, int, tuple[float, ...]]] = []
        self._watch_mode: int | None = None  # the mode we confirmed; any other is a takeover
        self._armed_seen = False
        self._mode_asks = 0
        self._arm_retry_s = -math.inf
        self._arm_asks = 0  # ARMs accepted but not shown in a HEARTBEAT
        self._ready_deadline_s = math.inf
        self._next_hb_vehicle_s = -math.inf
        self._stream_due_ms: float | None = None
        self._prestream_from_ms: int | None = None
        self._takeoff_deadline_ms: float | None = None
        self._takeoff_xy: tuple[float, float] | None = None
        self._track_t0_ms: int | None = None
        self._stage: MultirotorStage | None = None  # attitude output on a multirotor, from tracking on
        self._blend = VelocityBlend(cfg.velocity_blend_s)
        self._tracking_law: TrackingLaw | None = None  # from tracking on
        self._lost_since_ms: int | None = None
        self._end: tuple[str, ApfError | None] | None = None
        self._end_deadline_s = math.inf
        self._end_stage = "mode"  # of the end: "mode" (asking for hold/land), "until disarmed", "disarming"
        self._ticks_ms: deque[int] = deque(maxlen=21)

    # --- time --------------------------------------------------------------------------
    def wall(self, vehicle_s: float) -> float:
        return wall_timeout_s(vehicle_s, self.cfg.speedup)

    def vehicle_time_s(self, now: float) -> float:
        """The vehicle's clock now, extrapolated from its newest timestamp."""
        if self.v.time_boot_ms is None:
            return now * self.cfg.speedup
        return self.v.time_boot_ms / 1000.0 + max(0.0, now - self.v.position_rx_s) * self.cfg.speedup

    def command_timeout_s(self) -> float:
        return max(0.3, min(1.5, self.wall(1.0) + 0.2))

    @property
    def ap(self) -> Profile:
        """The autopilot profile, known from the first heartbeat on."""
        if self.profile is None:
            raise RuntimeError("no autopilot profile before the vehicle's first heartbeat")
        return self.profile

    @property
    def call(self) -> _Call:
        """The command in flight (phases that use this have started one)."""
        if self._call is None:
            raise RuntimeError("no command in flight")
        return self._call

    # --- what the status line shows -------------------------------------------------
    @property
    def mode_name(self) -> str:
        return (self.profile or ARDUPILOT).mode_name(self.v.mode)

    @property
    def altitude_m(self) -> float | None:
        return self.v.position_enu_m[2] if self.v.position_enu_m is not None else None

    @property
    def tracking_time_s(self) -> float | None:
        """Seconds of vehicle time since tracking began (None before)."""
        if self._track_t0_ms is None or self.v.time_boot_ms is None:
            return None
        return (self.v.time_boot_ms - self._track_t0_ms) / 1000.0

    @property
    def last_text(self) -> str:
        return self.v.statustext[-1][1] if self.v.statustext else ""

    def recent_text(self, now: float, within_s: float = 2.0) -> str:
        """What the vehicle said lately (STATUSTEXT), to explain a refusal."""
        return "; ".join(text for t, text in self.v.statustext if now - t <= self.wall(within_s) + 0.5)

    # --- inputs ------------------------------------------------------------------------
    def start(self, now: float) -> None:
        self._enter(Phase.CONNECTING, now)
        self._deadline_s = now + self.cfg.heartbeat_timeout_s  # wall: there is no vehicle clock yet
        self.detail = f"a heartbeat from system {self.cfg.vehicle_sysid}"
        self.tick(now)

    def request_stop(self) -> None:
        """Ctrl-C or SIGTERM: end as soon as it is safe, with the end action."""
        self.stop_requested = True

    def handle(self, ev: tm.Event, sysid: int, compid: int, now: float) -> None:
        """One decoded message of the vehicle's system, and when it arrived."""
        if self.phase is Phase.DONE or sysid != self.cfg.vehicle_sysid:
            return
        if isinstance(ev, tm.Heartbeat):
            self._on_heartbeat(ev, compid, now)
        elif compid != self.v.compid:
            self.stats["ignored_other_component"] += 1
        elif isinstance(ev, tm.LocalPosition):
            self._on_position(ev, now)
        elif isinstance(ev, tm.Attitude):
            if math.isfinite(ev.yaw_ned_rad):
                self.v.yaw_enu_rad = frames.yaw_ned_to_enu(ev.yaw_ned_rad)
                self.v.attitude_rx_s = now
                self.v.attitude_time_boot_ms = ev.time_boot_ms
            else:
                self.stats["rejected_attitude"] += 1
        elif isinstance(ev, tm.SysStatus):
            self.v.prearm_ok = ev.prearm_ok
        elif isinstance(ev, tm.EstimatorStatus):
            self.v.estimator_ok = ev.position_ok
        elif isinstance(ev, tm.LandedState):
            self.v.landed_state = ev.landed_state
        elif isinstance(ev, tm.StatusText):
            self.v.statustext.append((now, ev.text))
        elif isinstance(ev, tm.CommandAck):
            self._on_ack(ev)
        elif isinstance(ev, tm.HomePosition):
            self.v.home = (ev.lat_deg, ev.lon_deg, ev.alt_m)
            if hasattr(self.target, "set_home"):
                self.target.set_home(*self.v.home)
        elif isinstance(ev, tm.AutopilotVersion):
            self.v.version = version_text(ev.flight_sw_version)
        elif isinstance(ev, tm.ParamValue):
            if ev.name in self.v.params or len(self.v.params) < MAX_PARAMS:  # bounded: names come off the wire
                self.v.params[ev.name] = ev.value
            else:
                self.stats["params_not_kept"] += 1
        self._step(now)

    def tick(self, now: float) -> None:
        """Time passes: timeouts, retries, the GCS heartbeat."""
        if self.phase is Phase.DONE:
            return
        vt = self.vehicle_time_s(now)
        if vt >= self._next_hb_vehicle_s or vt < self._next_hb_vehicle_s - 2.0:  # (a vehicle clock reset)
            self.outbox.append(SendHeartbeat())
            self._next_hb_vehicle_s = vt + 1.0
        if self.phase in LINK_WATCHED and self._end is None:
            # judged here, not per message: the adapter drains the socket before each tick,
            # so after a stall of our own the newest data is in before the verdict
            try:
                self._check_link(now)
            except LinkTimeout as exc:
                self._finish_with(str(exc), exc, now)
        self._step(now)

    def take_outbox(self) -> list[Action]:
        out, self.outbox = self.outbox, []
        return out

    # --- message handlers ------------------------------------------------------------
    def _on_heartbeat(self, hb: tm.Heartbeat, compid: int, now: float) -> None:
        if hb.mav_type == mavlink.MAV_TYPE_GCS or hb.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
            self.stats["ignored_heartbeats"] += 1
            return  # a ground station, a gimbal, a camera: not the autopilot
        if self.v.compid is None:
            if self.cfg.vehicle_compid is not None and compid != self.cfg.vehicle_compid:
                self.stats["ignored_heartbeats"] += 1
                return
            self.v.compid, self.v.autopilot = compid, hb.autopilot
        elif compid != self.v.compid:
            self.stats["ignored_heartbeats"] += 1
            return
        self.v.mode, self.v.armed, self.v.system_status = hb.custom_mode, hb.armed, hb.system_status
        if hb.armed and self.phase in (Phase.ARMING, Phase.TAKING_OFF, Phase.TRACKING):
            self._armed_seen = True
        self._watch(hb, now)

    def _watch(self, hb: tm.Heartbeat, now: float) -> None:
        """From the confirmed mode on, any other mode (or a disarm) is someone else's doing."""
        if self._watch_mode is None or self._end is not None:
            return
        if hb.custom_mode != self._watch_mode:
            p = self.ap
            why = f"the vehicle left {p.mode_name(self._watch_mode)} for {p.mode_name(hb.custom_mode)}"
            if hb.system_status == mavlink.MAV_STATE_CRITICAL:
                why += " (its failsafe: MAV_STATE_CRITICAL)"
            self._taken_over(why, now)
        elif self._armed_seen and not hb.armed:
            self._taken_over("the vehicle was disarmed", now)

    def _on_position(self, ev: tm.LocalPosition, now: float) -> None:
        values = (*ev.position_ned_m, *ev.velocity_ned_m_s)
        if not all(math.isfinite(x) for x in values):
            self.stats["rejected_position_non_finite"] += 1
            return
        v = self.v
        if v.time_boot_ms is not None:
            dt_s = (ev.time_boot_ms - v.time_boot_ms) / 1000.0
            if dt_s <= 0:
                self.stats["rejected_position_old"] += 1
                return
            # a jump of the vehicle's clock far beyond what the wall clock allows
            if dt_s > (now - v.position_rx_s) * self.cfg.speedup * 3.0 + 1.0:
                self.stats["rejected_position_time_jump"] += 1
                return
            pos = frames.ned_to_enu(ev.position_ned_m)
            if v.position_enu_m is not None and math.dist(pos, v.position_enu_m) > MAX_SPEED_M_S * dt_s + 0.5:
                self.stats["rejected_position_jump"] += 1
                return
        v.time_boot_ms = ev.time_boot_ms
        v.position_enu_m = frames.ned_to_enu(ev.position_ned_m)
        v.velocity_enu_m_s = frames.ned_to_enu(ev.velocity_ned_m_s)
        v.steer_velocity_enu_m_s = self._blend.add(ev.time_boot_ms / 1000.0, v.position_enu_m, v.velocity_enu_m_s)
        v.position_rx_s = now
        self.stats["positions"] += 1
        self._stream(now)

    def _on_ack(self, ack: tm.CommandAck) -> None:
        call = self._call
        if call is None or ack.command != call.command or call.result is not None:
            self.stats["stray_acks"] += 1
            return
        if ack.result == mavlink.MAV_RESULT_IN_PROGRESS:  # the vehicle is on it: give it another timeout
            call.deadline += call.timeout_s
            return
        call.result = ack.result

    # --- phases ------------------------------------------------------------------------
    def _enter(self, phase: Phase, now: float, timeout_vehicle_s: float | None = None) -> None:
        self.phase, self._phase_s, self.detail = phase, now, ""
        self._deadline_s = now + self.wall(timeout_vehicle_s) if timeout_vehicle_s is not None else math.inf

    def _command(self, name: str, command: int, *params: float, attempts: int | None = None) -> None:
        p = tuple(float(x) for x in params) + (0.0,) * (7 - len(params))
        # before take-off, the setup's commands are retried until the readiness deadline
        setup = attempts is None and self.phase in SETUP_PHASES and self._ready_deadline_s < math.inf
        self._call = _Call(name, command, p, self.command_timeout_s(), attempts or self.cfg.command_attempts,
                           give_up_s=self._ready_deadline_s if setup else None)

    def _poll_call(self, now: float) -> str:
        """'pending', 'accepted', 'refused' or 'timeout' for the command in flight."""
        call = self._call
        if call is None:
            return "none"
        if (send := call.next_send(now)) is not None:
            self.outbox.append(send)
            if send.confirmation:
                self.stats["commands_resent"] += 1
        if call.result is not None:
            return "accepted" if call.result == mavlink.MAV_RESULT_ACCEPTED else "refused"
        return "timeout" if call.timed_out(now) else "pending"

    def _refused(self, now: float) -> CommandRejected:
        call = self.call
        return CommandRejected(call.name, result_name(call.result), self.recent_text(now))

    def _step(self, now: float) -> None:
        """Advance the phase as far as what has been seen allows."""
        for _ in range(8):  # a phase may finish at once; bounded
            before = self.phase
            try:
                self._run_phase(now)
            except ApfError as exc:
                self._finish_with(str(exc), exc, now)
            if self.phase is before or self.phase is Phase.DONE:
                return

    def _run_phase(self, now: float) -> None:
        ph = self.phase
        if ph in (Phase.HOLDING, Phase.LANDING):
            return self._run_end(now)
        if self.stop_requested and self._end is None:
            raise Interrupted("interrupted")
        if ph is Phase.CONNECTING:
            if self.v.compid is not None:
                return self._identify(now)
            if now >= self._deadline_s:
                raise LinkTimeout(f"a heartbeat from system {self.cfg.vehicle_sysid}", self.cfg.heartbeat_timeout_s)
            return
        if ph is Phase.CONFIGURING:
            return self._run_configure(now)
        if ph is Phase.READYING:
            return self._run_ready(now)
        if ph is Phase.PRESTREAMING:
            t_ms = self.v.time_boot_ms
            if t_ms is None:
                return None
            if self._prestream_from_ms is None:
                self._prestream_from_ms = t_ms
            if t_ms - self._prestream_from_ms >= self.cfg.prestream_s * 1000:
                self._ask_mode(now)
            return
        if ph is Phase.SWITCHING:
            return self._run_switch(now)
        if ph is Phase.ARMING:
            return self._run_arm(now)
        if ph is Phase.TAKING_OFF:
            return self._run_takeoff(now)
        if ph is Phase.TRACKING:
            return None  # driven by positions (_stream)

    def _identify(self, now: float) -> None:
        autopilot = self.v.autopilot if self.v.autopilot is not None else mavlink.MAV_AUTOPILOT_INVALID
        found = profile_for(autopilot)
        if self.profile is None:
            if found is None:
                raise ConfigError(f"system {self.cfg.vehicle_sysid} runs {autopilot_name(autopilot)}; "
                                  "apf-gcs flies ArduPilot and PX4 (force one with --autopilot)")
            self.profile = found
        self.outbox.append(Say(f"vehicle {self.cfg.vehicle_sysid}:{self.v.compid} is {self.ap.name} "
                               f"({autopilot_name(autopilot)}), mode {self.mode_name}"))
        if self.cfg.output == "attitude":
            if self.airframe == "ardrone" and self.ap.attitude_thrust == "collective":
                raise ConfigError(f"--airframe ardrone needs a climb-rate thrust; {self.ap.name} reads thrust as "
                                  "collective thrust: fly it with --airframe multirotor or --output velocity")
            how = ("the paper's eqs. 17-20 (a tilt is a speed)" if self.airframe == "ardrone" else
                   f"a velocity loop on the measured velocity (K_v {self._multirotor_params().k_v_1_s:g} 1/s"
                   f"{self._blend_note()}), "
                   f"tilt <= {self._multirotor_params().tilt_max_deg:g} deg, {self.ap.attitude_thrust} thrust")
            self.outbox.append(Say(f"attitude output for airframe {self.airframe}: {how}"))
            self._ask_climb_params()
        if self.v.armed:
            raise VehicleNotReady("the vehicle is armed already: apf-gcs arms it itself, on the ground")
        rate = self.cfg.rate_hz
        mid = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
        self._config_queue = [(f"SET_MESSAGE_INTERVAL({name})", mid, (getattr(mavlink, f"MAVLINK_MSG_ID_{name}"),
                                                                      1e6 / hz))
                              for name, hz in (("LOCAL_POSITION_NED", rate), ("ATTITUDE", rate),
                                               ("EXTENDED_SYS_STATE", 2.0), ("SYS_STATUS", 2.0), ("HEARTBEAT", 1.0),
                                               ("EKF_STATUS_REPORT" if self.profile is ARDUPILOT else
                                                "ESTIMATOR_STATUS", 1.0))]
        self._config_queue.append(("REQUEST_MESSAGE(HOME_POSITION)", mavlink.MAV_CMD_REQUEST_MESSAGE,
                                   (mavlink.MAVLINK_MSG_ID_HOME_POSITION,)))
        self._ask_version()
        self._call = None
        self._enter(Phase.CONFIGURING, now)

    def _blend_note(self) -> str:
        tau = self.cfg.velocity_blend_s
        return f", its drift from the position's rate taken out over {tau:g} s" if tau > 0 else ""

    CLIMB_PARAMS = ("WPNAV_SPEED_UP", "WPNAV_SPEED_DN")  # ArduPilot, cm/s: what thrust 1 and 0 climb at

    def _ask_climb_params(self) -> None:
        """WPNAV_SPEED_UP/DN, which scale a climb-rate thrust: needed by the multirotor stage only."""
        if self.cfg.output != "attitude" or self.airframe != "multirotor" or self.ap.attitude_thrust != "climb-rate":
            return
        for name in self.CLIMB_PARAMS:
            if name not in self.v.params:
                self.outbox.append(SendParamRead(name))

    @property
    def airframe(self) -> str:
        """The output stage of attitude output: as configured, or for "auto" the paper's for the
        bundled AR Drone and the multirotor's for anything else."""
        if self.cfg.airframe != "auto":
            return self.cfg.airframe
        return "ardrone" if self.cfg.bundled_sim else "multirotor"

    def _multirotor_params(self) -> MultirotorParams:
        return self.cfg.multirotor or for_law(self.cfg.law_name, self.cfg.preview)

    def _multirotor_stage(self) -> MultirotorStage:
        mp = self._multirotor_params()
        up, down = (self.v.params.get(n) for n in self.CLIMB_PARAMS)
        if self.ap.attitude_thrust == "climb-rate":
            mp = replace(mp, climb_up_m_s=up / 100.0 if up and up > 0 else mp.climb_up_m_s,
                         climb_down_m_s=down / 100.0 if down and down > 0 else mp.climb_down_m_s)
        return MultirotorStage(mp, self.ap.attitude_thrust, 1.0 / self.cfg.rate_hz)

    def _ask_version(self) -> None:
        """AUTOPILOT_VERSION, for the summary: asked without waiting for its ACK (nothing depends on it)."""
        if self.v.version is None:
            p = (float(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION),) + (0.0,) * 6
            self.outbox.append(SendCommand("REQUEST_MESSAGE(AUTOPILOT_VERSION)", mavlink.MAV_CMD_REQUEST_MESSAGE, p, 0))

    def _run_configure(self, now: float) -> None:
        """Each request in turn; a refusal or a silence costs a warning, never the flight."""
        while True:
            if self._call is None:
                if not self._config_queue:
                    self._ask_version()  # once more, in case the first was lost
                    self._ask_climb_params()
                    self._ready_deadline_s = now + self.wall(self.cfg.ready_timeout_s)
                    self._enter(Phase.READYING, now)
                    return
                name, cmd, params = self._config_queue.pop(0)
                self._command(name, cmd, *params, attempts=3)
            state = self._poll_call(now)
            if state == "pending":
                return
            if state != "accepted":
                what = result_name(self.call.result) if state == "refused" else "no answer"
                self.stats["optional_requests_failed"] += 1
                self.outbox.append(Say(f"warning: {self.call.name}: {what}; going on", True))
            self._call = None

    def not_ready(self, now: float) -> list[str]:
        """What the vehicle still lacks before apf-gcs may ask for a mode."""
        v, missing = self.v, []
        if v.system_status != mavlink.MAV_STATE_STANDBY:
            missing.append(f"system status STANDBY (now {MAV_STATE_NAMES.get(v.system_status, v.system_status)})")
        if not v.prearm_ok:
            missing.append("the pre-arm checks (SYS_STATUS)")
        if now - v.position_rx_s > self.wall(1.0):
            missing.append("a position estimate (LOCAL_POSITION_NED)")
        elif v.estimator_ok is False:
            missing.append("the estimator's position (EKF)")
        if now - v.attitude_rx_s > self.wall(1.0):
            missing.append("ATTITUDE")
        return missing

    def _run_ready(self, now: float) -> None:
        missing = self.not_ready(now)
        if not missing:
            if self.ap.stream_before_mode:
                self._prestream_from_ms = None
                self._enter(Phase.PRESTREAMING, now)
                self.detail = "before OFFBOARD"
            else:
                self._ask_mode(now)
            return
        self.detail = missing[0]
        if now >= self._ready_deadline_s:
            raise VehicleNotReady(f"not ready after {self.cfg.ready_timeout_s:g} s: waiting for {', '.join(missing)}"
                                  + (f" (vehicle: {self.last_text})" if self.last_text else ""))

    def _ask_mode(self, now: float) -> None:
        self._mode_asks = 0
        self._enter(Phase.SWITCHING, now)
        self._request_mode(self.ap.tracking_mode, now)

    def _request_mode(self, name: str, now: float) -> None:
        self._mode_asks += 1
        self._command(f"DO_SET_MODE({name})", mavlink.MAV_CMD_DO_SET_MODE, *self.ap.set_mode_params(name))
        self._deadline_s = math.inf
        self.detail = name

    def _confirm_mode(self, name: str, now: float) -> str:
        """'pending', 'confirmed', or raises: ask, get the ACK, then see it in the HEARTBEAT."""
        wanted = self.ap.mode_number(name)
        if self.v.mode == wanted and self._call is not None and self.call.sent > 0:
            # the HEARTBEAT is the confirmation: with the request sent, its ACK may have been lost
            if self.call.result is None:
                self.stats["mode_confirmed_before_ack"] += 1
            return "confirmed"
        state = self._poll_call(now)
        if state == "refused":
            raise self._refused(now)
        if state == "timeout":
            raise LinkTimeout(f"COMMAND_ACK of {self.call.name}", self.call.waited_s)
        if state == "accepted":
            if self._deadline_s == math.inf:
                self._deadline_s = now + self.wall(self.cfg.mode_timeout_s)
            if self.v.mode == wanted:
                return "confirmed"
            if now >= self._deadline_s:  # ACKed, yet the HEARTBEAT does not show it: ask again
                if self._mode_asks >= 3:
                    raise CommandRejected(self.call.name, "not shown in the HEARTBEAT",
                                          f"still {self.mode_name} after {self._mode_asks} accepted requests")
                self.stats["mode_requests_repeated"] += 1
                self._request_mode(name, now)
        return "pending"

    def _run_switch(self, now: float) -> None:
        if self._confirm_mode(self.ap.tracking_mode, now) == "confirmed":
            self._watch_mode = self.v.mode
            self._call = None
            self._enter(Phase.ARMING, now)

    def _run_arm(self, now: float) -> None:
        if self.v.armed:
            self._armed_seen = True
            self._call = None
            return self._start_takeoff(now)
        if self._call is None:
            if now < self._arm_retry_s:
                return
            self._command("ARM", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            self._deadline_s = math.inf
        state = self._poll_call(now)
        if state == "timeout":
            raise LinkTimeout("COMMAND_ACK of ARM", self.call.waited_s)
        if state == "refused":
            text = self.recent_text(now)
            if not text and now < self.call.deadline:
                return  # the STATUSTEXT that explains a refusal may follow its ACK: give it a moment
            if is_temporary(text) and now < self._ready_deadline_s:
                self.stats["arm_retries"] += 1
                self.detail = f"retrying: {text}"
                self._call = None
                self._arm_retry_s = now + self.wall(2.0)
                return
            raise self._refused(now)
        if state == "accepted":
            if self._deadline_s == math.inf:
                self._deadline_s = now + self.wall(self.cfg.mode_timeout_s)
            elif now >= self._deadline_s:
                # ACKed, yet no HEARTBEAT shows it armed (lost, late, or the vehicle changed its mind):
                # ask again, as for a mode, up to three times and within the readiness deadline
                self._arm_asks += 1
                if self._arm_asks >= 3 or now >= self._ready_deadline_s:
                    raise LinkTimeout("the vehicle to report armed", self._arm_asks * self.cfg.mode_timeout_s)
                self.stats["arm_requests_repeated"] += 1
                self._call = None

    def _start_takeoff(self, now: float) -> None:
        self._enter(Phase.TAKING_OFF, now)
        self.detail = f"to {self.cfg.takeoff_alt_m:g} m"
        self._takeoff_deadline_ms = None
        p = self.v.position_enu_m or (0.0, 0.0, 0.0)
        self._takeoff_xy = (p[0], p[1])
        self._takeoff_z0_m = p[2]
        self._refusal_wait_s = None
        self.fence = self.cfg.fence.at(p[0], p[1]) if self.cfg.fence is not None else None  # home: here
        if self.ap.takeoff_by_command:
            self._command("NAV_TAKEOFF", mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, self.cfg.takeoff_alt_m)
        else:
            self._call = None
            self.airborne = True  # PX4 spools up and climbs on our setpoints from now on

    def _leaving_ground(self) -> bool:
        p, xy0 = self.v.position_enu_m, self._takeoff_z0_m
        climbing = p is not None and xy0 is not None and p[2] > xy0 + 0.1
        return climbing or self.v.landed_state in (mavlink.MAV_LANDED_STATE_TAKEOFF, mavlink.MAV_LANDED_STATE_IN_AIR)

    def _run_takeoff(self, now: float) -> None:
        if self.ap.takeoff_by_command and not self.airborne:
            state = self._poll_call(now)
            if state in ("pending", "timeout") and self.call.sent > 0 and self._leaving_ground():
                state = "accepted"  # the vehicle's climb answers the command: its ACK was lost
                self.stats["takeoff_seen_before_ack"] += 1
            if state == "refused" and self.call.sent > 1:
                # a resend whose first copy was obeyed (its ACK lost) is refused as "already
                # flying", on ArduCopter as here: the vehicle leaving the ground says so
                if self._leaving_ground():
                    state = "accepted"
                    self.stats["takeoff_resend_refused_while_climbing"] += 1
                else:
                    if self._refusal_wait_s is None:
                        self._refusal_wait_s = now + self.wall(self.cfg.mode_timeout_s)
                    if now < self._refusal_wait_s:
                        return
            if state == "refused":
                raise self._refused(now)
            if state == "timeout":
                raise LinkTimeout("COMMAND_ACK of NAV_TAKEOFF", self.call.waited_s)
            if state != "accepted":
                return
            self.airborne = True
        alt = self.cfg.takeoff_alt_m
        if self.v.position_enu_m is None or self.v.time_boot_ms is None:
            return
        if self._takeoff_deadline_ms is None:
            self._takeoff_deadline_ms = self.v.time_boot_ms + (alt / 0.3 + 20.0) * 1000.0
        if self.v.position_enu_m[2] >= alt - (0.05 if self.ap.takeoff_by_command else 0.15):
            self._enter(Phase.TRACKING, now)
            self._stream_due_ms = None
        elif self.v.time_boot_ms > self._takeoff_deadline_ms:  # a slow climb is not a lost link
            raise TakeoffFailed(f"the vehicle did not climb to {alt:g} m within {alt / 0.3 + 20.0:g} s "
                                f"(it is at {self.v.position_enu_m[2]:.2f} m)")

    def _check_link(self, now: float) -> None:
        lim = self.wall(self.cfg.link_timeout_s)
        ages = (("LOCAL_POSITION_NED", now - self.v.position_rx_s), ("ATTITUDE", now - self.v.attitude_rx_s))
        if any(age > lim for _, age in ages):  # name every stream that went quiet, not just the first
            raise LinkTimeout(" and ".join(name for name, age in ages if age > 0.5 * lim) + " (link lost)", lim)

    # --- the setpoint stream ---------------------------------------------------------
    def _streaming(self) -> bool:
        if self._end is not None:
            return False
        if self.phase is Phase.TRACKING:
            return True
        return self.profile is not None and self.ap.stream_before_mode and self.phase in (
            Phase.PRESTREAMING, Phase.SWITCHING, Phase.ARMING, Phase.TAKING_OFF)

    def _stream(self, now: float) -> None:
        """A new position: the setpoint it calls for, on the schedule of the control rate."""
        if not self._streaming():
            return
        t_ms = self.v.time_boot_ms
        if t_ms is None:
            return
        period_ms = 1000.0 / self.cfg.rate_hz
        due = self._stream_due_ms
        if due is not None and t_ms + 0.25 * period_ms < due:
            return  # faster than our rate
        due = (due if due is not None else t_ms) + period_ms
        self._stream_due_ms = due if due >= t_ms else t_ms + period_ms  # after a gap: from now
        if self.phase is Phase.TRACKING:
            self._track(t_ms, now)
        elif self.phase is Phase.TAKING_OFF and self.airborne:
            self._climb(t_ms)
        else:
            self._hold_setpoint(t_ms)

    def _hold_setpoint(self, t_ms: int) -> None:
        """A stop: zero velocity, or a level attitude holding altitude."""
        if self.cfg.output == "velocity":
            self.outbox.append(SendVelocity(t_ms, (0.0, 0.0, 0.0), 0.0))
        elif self._stage is not None and self.v.yaw_enu_rad is not None:  # a multirotor brakes to a stop
            sp = self._stage.step(t_ms / 1000.0, (0.0, 0.0, 0.0), self.v.steer_velocity_enu_m_s, self.v.yaw_enu_rad,
                                  0.0)
            self.outbox.append(SendAttitude(t_ms, sp.q_wxyz, 0.0, sp.thrust))
        else:
            q = frames.euler_to_quaternion(0.0, 0.0, frames.yaw_enu_to_ned(self.v.yaw_enu_rad or 0.0))
            self.outbox.append(SendAttitude(t_ms, q, 0.0, 0.5))
        self.stats["hold_setpoints"] += 1

    def _climb(self, t_ms: int) -> None:
        """PX4's take-off: a capped proportional climb to the take-off altitude, holding x, y."""
        p, xy = self.v.position_enu_m, self._takeoff_xy
        if p is None or xy is None:
            return
        k = 1.0
        up = max(-0.5, min(1.0, k * (self.cfg.takeoff_alt_m - p[2])))
        e = max(-0.5, min(0.5, 0.5 * (xy[0] - p[0])))
        n = max(-0.5, min(0.5, 0.5 * (xy[1] - p[1])))
        self.outbox.append(SendVelocity(t_ms, frames.enu_to_ned((e, n, up)), 0.0))
        self.stats["climb_setpoints"] += 1

    def _track(self, t_ms: int, now: float) -> None:
        cfg, v = self.cfg, self.v
        pos, yaw = v.position_enu_m, v.yaw_enu_rad
        if pos is None or yaw is None or v.attitude_time_boot_ms is None or (
                abs(t_ms - v.attitude_time_boot_ms) > 1000.0 * cfg.link_timeout_s):
            # no yaw of this moment for eq. 15: hold. Staleness is judged on the vehicle's clock, since
            # a backlog read after a stall of ours interleaves the two streams; a stream that really
            # went quiet is the link check's verdict (tick), on the wall clock
            self.stats["stale_attitude_holds"] += 1
            return self._hold_setpoint(t_ms)
        if self._track_t0_ms is None:
            self._track_t0_ms = t_ms
            if cfg.output == "attitude" and self.airframe == "multirotor":
                self._stage = self._multirotor_stage()
            self._tracking_law = TrackingLaw(cfg.law_name, cfg.law, cfg.preview, cfg.scales, self.fence)
            if hasattr(self.target, "start"):
                self.target.start(t_ms / 1000.0)
        mission_t = (t_ms - self._track_t0_ms) / 1000.0
        if mission_t >= self.duration_s:
            return self._finish_with("mission complete", None, now)
        sample = self.target.sample(t_ms / 1000.0, now)
        if sample is None:
            self._hold_setpoint(t_ms)
            self._lost_since_ms = self._lost_since_ms if self._lost_since_ms is not None else t_ms
            self.stats["target_lost_ticks"] += 1
            if (t_ms - self._lost_since_ms) / 1000.0 > cfg.target_lost_end_s:
                exc = TargetLost(f"no fresh target sample for {cfg.target_lost_end_s:g} s")
                self._finish_with("target lost", exc, now)
            return
        self._lost_since_ms = None
        out = self._law(t_ms / 1000.0, pos, v.steer_velocity_enu_m_s, yaw, sample)
        nan = math.nan
        if cfg.output == "velocity":
            sp = out.velocity
            v_ned, rate = frames.enu_to_ned(sp.velocity_enu_m_s), frames.yaw_rate_enu_to_ned(sp.yaw_rate_enu_rad_s)
            self.outbox.append(SendVelocity(t_ms, v_ned, rate))
            sent = [*v_ned, rate, nan, nan, nan, nan]  # SETPOINT_COLUMNS
        elif self._stage is not None:
            c = out.commands
            a = self._stage.step(t_ms / 1000.0, out.v_cmd_enu_m_s, v.steer_velocity_enu_m_s, yaw,
                                 c.yaw_rate * cfg.scales.yaw_rate_rad_s, out.accel_ff_enu_m_s2)
            self.outbox.append(SendAttitude(t_ms, a.q_wxyz, a.yaw_rate_rad_s, a.thrust))
            sent = [nan, nan, nan, a.yaw_rate_rad_s, a.roll_rad, a.pitch_rad, a.yaw_rad, a.thrust]
        else:
            c, s = out.commands, cfg.scales
            roll, pitch = frames.tilt_flu_to_mavlink(c.roll * s.roll_angle_rad, c.pitch * s.pitch_angle_rad)
            yaw_ned = frames.yaw_enu_to_ned(yaw)
            q = frames.euler_to_quaternion(roll, pitch, yaw_ned)
            rate, thrust = frames.yaw_rate_enu_to_ned(c.yaw_rate * s.yaw_rate_rad_s), 0.5 + 0.5 * c.vertical
            self.outbox.append(SendAttitude(t_ms, q, rate, thrust))
            sent = [nan, nan, nan, rate, roll, pitch, yaw_ned, thrust]
        self.stats["setpoints"] += 1
        row = log_row(mission_t, sample.position_enu_m, sample.velocity_enu_m_s, pos, v.velocity_enu_m_s, yaw, out)
        self.outbox.append(LogRow(row + [t_ms] + sent, v.position_rx_s))
        self.last_error_m = row[-1]
        self._ticks_ms.append(t_ms)
        if len(self._ticks_ms) > 1 and self._ticks_ms[-1] > self._ticks_ms[0]:
            self.loop_hz = (len(self._ticks_ms) - 1) / ((self._ticks_ms[-1] - self._ticks_ms[0]) / 1000.0)

    def _law(self, t_s: float, pos: Vec3, vel: Vec3, yaw: float, sample) -> LawOutput:
        """The law's output for this sample (a mission target is looked ahead by the preview law)."""
        assert self._tracking_law is not None
        lookahead = getattr(self.target, "lookahead", None)
        out, outside = self._tracking_law(t_s, pos, vel, yaw, sample.position_enu_m, sample.velocity_enu_m_s,
                                          (lambda dt: lookahead(t_s, dt)) if lookahead is not None else None)
        if self.fence is not None:
            self.stats["target_outside_fence"] += outside  # tracked at the fence's edge
        return out

    # --- the end -----------------------------------------------------------------------
    def abort(self, error: ApfError) -> None:
        """The vehicle is gone (a bundled simulator exited): end at once, send nothing."""
        if self.phase is not Phase.DONE:
            self._end = ("link lost" if self.airborne else "no vehicle", error)
            self.outbox = [a for a in self.outbox if isinstance(a, (LogRow, Say))]
            self._done()

    def _taken_over(self, why: str, now: float) -> None:
        self._end = ("pilot took over", PilotTookOver(f"{why}: apf-gcs stopped commanding"))
        self.outbox = [a for a in self.outbox if isinstance(a, (LogRow, Say))]  # nothing more is sent
        self._done()

    def _finish_with(self, reason: str, error: ApfError | None, now: float) -> None:
        """End the flight: stop, then hold or land (airborne) or disarm (on the ground)."""
        if self._end is not None:
            return
        if isinstance(error, LinkTimeout):
            reason = "link lost" if self.airborne else "no vehicle"
        elif isinstance(error, CommandRejected):
            reason = f"refused: {error.command} {error.result}"
        elif isinstance(error, Interrupted):
            reason = "interrupted"
        elif isinstance(error, TakeoffFailed):
            reason = "take-off failed"
        elif error is not None and not isinstance(error, TargetLost):
            reason = type(error).__name__
        self._end = (reason, error)
        self._watch_mode = None
        if self.profile is None or self.v.compid is None:
            return self._done()
        t_ms = self.v.time_boot_ms or 0
        if not self.airborne:
            self._call = None
            if self.v.armed:  # armed on the ground and going nowhere: disarm
                self._command("DISARM", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, attempts=3)
                self._enter(Phase.LANDING, now)
                self._end_stage = self.detail = "disarming"
                return
            return self._done()
        for _ in range(3):
            self._hold_setpoint(t_ms)
        mode = self.ap.land_mode if self.cfg.end_action == "land" else self.ap.hold_mode
        self._mode_asks = 0
        self._enter(Phase.LANDING if self.cfg.end_action == "land" else Phase.HOLDING, now)
        self._request_mode(mode, now)
        self._end_stage = "mode"
        self._end_deadline_s = now + self.wall(self.cfg.mode_timeout_s * 3 + 2.0)

    def _run_end(self, now: float) -> None:
        if self._end_stage == "disarming":
            state = self._poll_call(now)
            if state != "pending" or not self.v.armed:
                return self._done()
            return None
        if self._end_stage == "until disarmed":
            if not self.v.armed:
                return self._done()
            if now >= self._deadline_s:
                return self._end_failed(LinkTimeout("the vehicle to land and disarm", self.cfg.takeoff_alt_m / 0.4
                                                    + 30.0))
            return None
        mode = self.ap.land_mode if self.phase is Phase.LANDING else self.ap.hold_mode
        try:
            state = self._confirm_mode(mode, now)
        except ApfError as exc:
            return self._end_failed(exc)
        if state == "pending":
            if now >= self._end_deadline_s:
                return self._end_failed(LinkTimeout(f"the vehicle to show {mode}", self.cfg.mode_timeout_s * 3))
            return None
        if self.phase is Phase.LANDING:
            self._end_stage = self.detail = "until disarmed"
            self._deadline_s = now + self.wall(self.cfg.takeoff_alt_m / 0.4 + 30.0)
            return None
        self._done()

    def _end_failed(self, exc: ApfError) -> None:
        self.stats["end_action_failed"] += 1
        self.outbox.append(Say(f"warning: end action {self.cfg.end_action} failed: {exc}", True))
        self._done()

    def _done(self) -> None:
        reason, error = self._end if self._end is not None else ("stopped", None)
        self.outcome = Outcome(reason, error)
        self.phase = Phase.DONE
        self.detail = ""
        self._call = None
