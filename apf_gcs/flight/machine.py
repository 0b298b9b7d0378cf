"""The tracking flight as a pure state machine: a small coordinator chaining phases.

No sockets, no asyncio, no clock reads: the adapter (``session.py``) feeds it
what the vehicle says (``telemetry`` events) with the monotonic time they
arrived, calls :meth:`Flight.tick` a few dozen times a second, and carries out
the actions it leaves in :attr:`Flight.outbox` (commands, setpoints, GCS
heartbeats, log rows, messages for the user). The same machine flies the live
flight and the in-process tests, where a fake vehicle and a fake clock drive
it at any speed.

The coordinator owns what the phases share, one object per job: the
vehicle's state (``v``: ``vehicle.VehicleState``), the one command in flight
(``commands.Transaction``), the setpoint stream (``stream``), the outbox and
the counters. The phases (``phases/``, one file each) run in the order of
:attr:`Flight.PLAN`, each with its own timeout and exit reason; a phase that
does not apply to this flight (``applies``) is skipped, so a new phase is a new
file and one entry in the plan. Whatever ends the flight (an error, a stop, the
end of the plan) goes through :meth:`Flight.finish`, which picks the end's
phase: hold, land, or disarm on the ground.

Time: vehicle time is LOCAL_POSITION_NED's ``time_boot_ms``; timeouts are
given in vehicle seconds and run on the wall clock divided by ``speedup``
(never shorter than WALL_FLOOR_S of wall time, so a loaded machine that
stalls for a moment is not a lost link). The GCS HEARTBEAT goes out once a
second of vehicle time.
"""

from __future__ import annotations

import math
from collections import Counter

from apf_gcs.core.errors import (ApfError, CommandRejected, EnvelopeError, Interrupted, LinkTimeout, PilotTookOver,
                                 PoseLost, ScheduleSlipped, TakeoffFailed, TargetLost)
from apf_gcs.core.fence import Fence
from apf_gcs.core.landing import Landing
from apf_gcs.mavlink import telemetry as tm
from apf_gcs.mavlink.autopilots import ARDUPILOT, PROFILES, Profile
from apf_gcs.mavlink.dialect import mavlink

from .actions import (SETPOINT_COLUMNS, Action, LogRow, Outcome, Say, SendAttitude, SendCommand, SendHeartbeat,
                      SendParamRead, SendParamSet, SendVelocity)
from .commands import Transaction, TxState
from .config import WALL_FLOOR_S, FlightConfig, wall_timeout_s
from .phases.arm import Arm
from .phases.base import Step
from .phases.configure import Configure
from .phases.connect import Identify
from .guard import Guard
from .phases.end import END_PHASES, Disarm, EndHold
from .phases.failsafes import Failsafes
from .phases.land_on_target import LandOnTarget
from .phases.mode import SwitchMode
from .phases.prestream import Prestream
from .phases.ready import Ready
from .phases.takeoff import TakeOff
from .phases.track import Track
from .ports import (Advance, Airborne, Answered, Armed, Ended, EndFailed, Enter, Fact, FenceIs, Finish, Grounded,
                    HomeAt, Identified, LandingBegun, ModeConfirmed, Next, Phase, ReadyBy, StepView, TrackEntered,
                    TrackStarts, Verdict)
from .schedule import Schedule
from .stream import SetpointStream
from .targets import TargetSource
from .vehicle import Seen, VehicleState

__all__ = ["Flight", "FlightConfig", "Phase", "Outcome", "SETPOINT_COLUMNS", "WALL_FLOOR_S", "wall_timeout_s",
           "SendCommand", "SendVelocity", "SendAttitude", "SendHeartbeat", "SendParamRead",
           "SendParamSet", "LogRow", "Say"]


class Flight:
    """One flight, from the first heartbeat to the end action."""

    PLAN: tuple[type[Step], ...] = (Identify, Configure, Failsafes, Ready, Prestream, SwitchMode, Arm, TakeOff,
                                    Track, LandOnTarget)

    def __init__(self, cfg: FlightConfig, target: TargetSource, trajectory_duration_s: float | None = None, pose=None):
        self.cfg, self.target = cfg, target
        self.pose = pose  # the vehicle's own pose feed (--vehicle-pose: flight/pose.py), or None: it has its own
        self.pad = target.pad  # what a landing on the target lands on (targets.AbovePad)
        self.landing: Landing | None = None  # from a landing on the target's start
        self.duration_s = cfg.duration_s if cfg.duration_s is not None else (
            trajectory_duration_s if trajectory_duration_s is not None else math.inf)
        self.stats: Counter[str] = Counter()
        self.v = VehicleState(speedup=cfg.speedup, wanted_compid=cfg.vehicle_compid,
                              velocity_blend_s=cfg.velocity_blend_s, stats=self.stats)
        self.profile: Profile | None = PROFILES.get(cfg.autopilot)
        self.outbox: list[Action] = []
        self.stream = SetpointStream(cfg, self.v, self.outbox.append, self.stats)
        self.schedule = Schedule(1.0 / cfg.rate_hz, cfg.speedup, cfg.max_late, cfg.max_gap_s, max_slow=cfg.max_slow)
        self.outcome: Outcome | None = None
        self.current: StepView = Identify(self)
        self.pending: Transaction | None = None  # the one command in flight: ACKs go to it
        self.airborne = False
        self.stop_requested = False
        self.fence: Fence | None = None  # about the take-off point, once it is known
        self.home_xy_m: tuple[float, float] | None = None  # the take-off point (ENU), once it is known
        self.ready_deadline_s = math.inf  # wall: boot, EKF, pre-arm and the setup's retries
        self.watch_mode: int | None = None  # the mode we confirmed; any other is a takeover
        self.armed_seen = False
        self.track_t0_ms: int | None = None  # the vehicle time tracking began (the mission's time 0)
        self.ending: tuple[str, ApfError | None] | None = None
        self.guard = Guard(self)
        self._next_hb_vehicle_s = -math.inf

    # --- the parts' services -------------------------------------------------------------
    def wall(self, vehicle_s: float) -> float:
        return self.cfg.wall(vehicle_s)

    def vehicle_time_s(self, now: float) -> float:
        """The vehicle's clock now, extrapolated from its newest timestamp."""
        if self.v.time_boot_ms is None:
            return now * self.cfg.speedup
        return self.v.time_boot_ms / 1000.0 + max(0.0, now - self.v.position_rx_s) * self.cfg.speedup

    @property
    def ap(self) -> Profile:
        """The autopilot profile, known from the first heartbeat on."""
        if self.profile is None:
            raise RuntimeError("no autopilot profile before the vehicle's first heartbeat")
        return self.profile

    def ask(self, name: str, command: int, *params: float, attempts: int | None = None) -> Transaction:
        """A command, put in flight (the one ACKs go to). A setup phase's are retried until the
        readiness deadline unless ``attempts`` is given."""
        p = tuple(float(x) for x in params) + (0.0,) * (7 - len(params))
        setup = attempts is None and self.current.setup and self.ready_deadline_s < math.inf
        timeout = max(0.3, min(1.5, self.wall(1.0) + 0.2))
        self.pending = Transaction(name, command, p, timeout, attempts or self.cfg.command_attempts,
                                   give_up_s=self.ready_deadline_s if setup else None)
        return self.pending

    def transact(self, tx: Transaction, now: float) -> TxState:
        """Send what is due of ``tx``; its state."""
        if (send := tx.next_send(now)) is not None:
            self.outbox.append(send)
            if send.confirmation:
                self.stats["commands_resent"] += 1
        return tx.state(now)

    def recent_text(self, now: float) -> str:
        """What the vehicle said in the last 2 s of vehicle time, to explain a refusal."""
        return self.v.recent_text(now, self.wall(2.0) + 0.5)

    def refused(self, tx: Transaction, now: float) -> CommandRejected:
        return tx.rejected(self.recent_text(now))

    # --- what the status line shows ----------------------------------------------------
    @property
    def phase(self) -> Phase:
        return Phase.DONE if self.outcome is not None else self.current.phase

    @property
    def detail(self) -> str:
        return "" if self.outcome is not None else self.current.detail

    @property
    def mode_name(self) -> str:
        return (self.profile or ARDUPILOT).mode_name(self.v.mode)

    @property
    def tracking_time_s(self) -> float | None:
        """Seconds of vehicle time since tracking began (None before)."""
        if self.track_t0_ms is None or self.v.time_boot_ms is None:
            return None
        return (self.v.time_boot_ms - self.track_t0_ms) / 1000.0

    # --- inputs ------------------------------------------------------------------------
    def start(self, now: float) -> None:
        if self.cfg.choice:
            self.outbox.append(Say(self.cfg.choice))
        self.outbox.append(Say(self.guard.describe()))
        self.current.enter(now)
        self.tick(now)

    def request_stop(self) -> None:
        """Ctrl-C or SIGTERM: end as soon as it is safe, with the end action."""
        self.stop_requested = True

    def handle(self, ev: tm.Event, sysid: int, compid: int, now: float) -> None:
        """One decoded message of the vehicle's system, and when it arrived."""
        if self.outcome is not None or sysid != self.cfg.vehicle_sysid:
            return
        seen = self.v.update(ev, compid, now)
        if seen is Seen.HEARTBEAT:
            assert isinstance(ev, tm.Heartbeat)
            if ev.armed and self.current.armed_matters:
                self.armed_seen = True
            self._watch(ev, now)
            self.guard.on_heartbeat(ev.system_status == mavlink.MAV_STATE_CRITICAL, now)
        elif seen is Seen.POSITION:
            self._stream(now)
            self.guard.on_position(now)
        elif seen is Seen.BATTERY:
            self.guard.on_battery(now)
        elif seen is Seen.STATUSTEXT:
            self.guard.on_statustext(now)
        elif seen is Seen.ESTIMATOR_RESET:
            self.guard.on_estimator_reset(now)
        elif seen is Seen.FENCE_BREACH:
            self.guard.on_autopilot_fence(now)
        elif seen is Seen.PARAM:
            self.guard.on_param()
        elif seen is Seen.ACK:
            assert isinstance(ev, tm.CommandAck)
            tx = self.pending
            if tx is None or ev.command != tx.command or tx.result is not None:
                self.stats["stray_acks"] += 1
            else:
                tx.acked(ev.result)
        elif seen is Seen.HOME and self.v.home is not None:
            h = self.v.home
            self.target.set_home(h.lat_deg, h.lon_deg, h.alt_m)
        self._step(now)

    def tick(self, now: float) -> None:
        """Time passes: timeouts, retries, the GCS heartbeat."""
        if self.outcome is not None:
            return
        vt = self.vehicle_time_s(now)
        if vt >= self._next_hb_vehicle_s or vt < self._next_hb_vehicle_s - 2.0:  # (a vehicle clock reset)
            self.outbox.append(SendHeartbeat())
            self._next_hb_vehicle_s = vt + 1.0
        if self.current.watches_link and self.ending is None:
            # judged here, not per message: the adapter drains the socket before each tick,
            # so after a stall of our own the newest data is in before the verdict
            try:
                self.guard.check_link(now)
            except (LinkTimeout, PoseLost) as exc:
                self.finish(str(exc), exc, now)
        if self.pose is not None and self.airborne and self.ending is None:
            self.guard.on_pose(now)
        self._step(now)

    def sent(self, time_boot_ms: int, dropped: int = 0, answer_wall_s: float | None = None) -> None:
        """The adapter sent the setpoint of this vehicle time, having dropped ``dropped`` before it, or (with
        ``answer_wall_s``) logged how long after its position arrived it went out: for the schedule."""
        if self.track_t0_ms is not None and self.ending is None:
            if answer_wall_s is None:
                self.schedule.sent(time_boot_ms, dropped, self.stream.near_bound_s)
            else:
                self.schedule.answered(time_boot_ms, answer_wall_s)

    def take_outbox(self) -> list[Action]:
        out = self.outbox.copy()
        self.outbox.clear()  # (the same list: the stream appends to it)
        return out

    # --- watching ------------------------------------------------------------------------
    def _watch(self, hb: tm.Heartbeat, now: float) -> None:
        """From the confirmed mode on, any other mode (or a disarm) is someone else's doing."""
        if self.watch_mode is None or self.ending is not None:
            return
        if hb.custom_mode != self.watch_mode:
            p = self.ap
            why = f"the vehicle left {p.mode_name(self.watch_mode)} for {p.mode_name(hb.custom_mode)}"
            if hb.system_status == mavlink.MAV_STATE_CRITICAL:
                why += " (its failsafe: MAV_STATE_CRITICAL)"
            self.taken_over(why, now)
        elif self.armed_seen and not hb.armed and self.current.armed_matters:
            if (nxt := self.current.disarmed(now)) is None:  # not taken in the phase's stride
                return self.taken_over("the vehicle was disarmed", now)
            self._apply(nxt, now)

    def _stream(self, now: float) -> None:
        """A new position: the setpoint it calls for, if the phase streams and one is due."""
        if self.ending is not None or not self.current.streams:
            return
        t_ms = self.stream.due()
        if t_ms is None:
            return
        # after a stall of ours, a jump of the estimate, a pose it does not follow: stop first
        if self.current.guarded and (self.schedule.braking(t_ms, now) or self.guard.estimate.braking(t_ms)):
            return self.stream.hold(t_ms)
        self._apply(self.current.setpoint(t_ms, now), now)

    # --- the plan ------------------------------------------------------------------------
    def _step(self, now: float) -> None:
        """Advance the phases as far as what has been seen allows."""
        for _ in range(8):  # a phase may finish at once; bounded
            before = self.current
            try:
                if not before.ending and self.stop_requested and self.ending is None:
                    raise Interrupted("interrupted")
                self._apply(before.step(now), now)
            except ApfError as exc:
                self.finish(str(exc), exc, now)
            if self.current is before or self.outcome is not None:
                return

    def tell(self, *facts: Fact) -> None:
        """What a part found (``ports``' facts), applied here alone."""
        for fact in facts:
            apply_fact(self, fact)

    def _apply(self, nxt: Next | None, now: float) -> None:
        """Where a phase said the flight goes next (``ports``' transitions)."""
        match nxt:
            case Advance():
                self.advance(now)
            case Enter(step):
                self.goto(step, now)
            case Finish(reason, error):
                self.finish(reason, error, now)
            case Ended():
                self.done()
            case EndFailed(error):
                self.end_failed(error)

    def goto(self, step: StepView, now: float) -> None:
        self.current = step
        step.enter(now)

    def advance(self, now: float) -> None:
        """On to the next phase of the plan that applies; past the last, the mission is complete."""
        kind = type(self.current)
        rest = self.PLAN[self.PLAN.index(kind) + 1:] if kind in self.PLAN else ()
        nxt = next((k for k in rest if k.applies(self)), None)
        if nxt is None:  # the end, flown
            return self.finish("mission complete", None, now)
        self.goto(nxt(self), now)

    # --- the end -----------------------------------------------------------------------
    def abort(self, error: ApfError) -> None:
        """The vehicle is gone (a bundled simulator exited): end at once, send nothing."""
        if self.outcome is None:
            self.ending = ("link lost" if self.airborne else "no vehicle", error)
            self.outbox[:] = [a for a in self.outbox if isinstance(a, (LogRow, Say))]
            self.done()

    def taken_over(self, why: str, now: float) -> None:
        """Someone else (a pilot, a station, the autopilot's failsafe) has the vehicle: send nothing more."""
        said = self.guard.failsafe_text(now)
        if said and said not in why:
            why += f" (the autopilot says: {said})"
        self.ending = ("pilot took over", PilotTookOver(f"{why}: apf-gcs stopped commanding"))
        self.outbox[:] = [a for a in self.outbox if isinstance(a, (LogRow, Say))]  # nothing more is sent
        self.done()

    def finish(self, reason: str, error: ApfError | None, now: float) -> None:
        """End the flight: stop, then hold or land (airborne) or disarm (on the ground). Without an error (the
        job done: the mission's, or the formation's), no measurement if the schedule slipped."""
        if self.ending is not None:
            return
        if error is None and (why := self.schedule.slipped(self.ap.setpoint_timeout_s(self.v.params))):
            reason, error = "schedule slipped", ScheduleSlipped(why)
        self.ending = (end_reason(reason, error, self.airborne), error)
        self.watch_mode = None
        if self.profile is None or self.v.compid is None:
            return self.done()
        if not self.airborne:
            self.pending = None
            return self.goto(Disarm(self), now) if self.v.armed else self.done()
        for _ in range(3):
            self.stream.hold(self.v.time_boot_ms or 0)
        action = error.action if isinstance(error, EnvelopeError) else self.cfg.end_action
        self.goto(END_PHASES.get(action, EndHold)(self), now)  # land-on-target's own failures: hold

    def end_failed(self, exc: ApfError) -> None:
        self.stats["end_action_failed"] += 1
        self.outbox.append(Say(f"warning: end action {self.current.detail or self.cfg.end_action} failed: {exc}",
                               True))
        self.done()

    def done(self) -> None:
        reason, error = self.guard.estimate.concluded(*(self.ending if self.ending is not None else ("stopped", None)))
        self.outcome = Outcome(reason, error)
        self.pending = None


def apply_fact(f: Flight, fact: Fact) -> None:
    """One fact a part told (``flight/ports.py``): the machine's own state, and the parts it moves."""
    match fact:
        case Identified(profile):
            f.profile = profile
        case Answered():
            f.pending = None
        case ReadyBy(deadline_s):
            f.ready_deadline_s = deadline_s
        case HomeAt(x_m, y_m):
            f.home_xy_m = (x_m, y_m)
            f.fence = f.cfg.fence.at(x_m, y_m) if f.cfg.fence is not None else None
        case Airborne():
            f.airborne = True
            f.v.rereference = f.pose is None  # its jumps are taken out (on a pose, the pose's frame is the world)
        case Grounded():
            f.airborne, f.pending = False, None
        case Armed():
            f.armed_seen, f.pending = True, None
        case ModeConfirmed(mode):
            f.watch_mode, f.pending = mode, None
        case TrackEntered():
            f.stream.restart()
            f.schedule.restart()
            f.guard.start()
        case TrackStarts(t_ms):
            f.track_t0_ms = t_ms
            f.stream.start_tracking(f.ap, f.fence, t_ms)
            f.target.start(t_ms / 1000.0)
        case LandingBegun(landing):
            f.landing = landing
            f.stream.restart()
        case FenceIs(fence):
            if f.stream.law is not None:
                f.stream.law.set_fence(fence)
            f.guard.hold_to(fence)
        case Verdict(reason, error):
            f.ending, f.watch_mode = (reason, error), None


def end_reason(reason: str, error: ApfError | None, airborne: bool) -> str:
    """The summary's end_reason for what ended a flight."""
    if isinstance(error, LinkTimeout):
        return "link lost" if airborne else "no vehicle"
    if isinstance(error, CommandRejected):
        return f"refused: {error.command} {error.result}"
    if isinstance(error, Interrupted):
        return "interrupted"
    if isinstance(error, TakeoffFailed):
        return "take-off failed"
    if isinstance(error, ScheduleSlipped):
        return "schedule slipped"
    if isinstance(error, EnvelopeError):
        return str(error)  # the rule's own words: "fence breached: ...", "diverging: ..."
    if error is not None and not isinstance(error, TargetLost):
        return type(error).__name__
    return reason
