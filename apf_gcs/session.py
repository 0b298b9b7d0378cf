"""A tracking flight over MAVLink, as one asyncio TaskGroup.

Tasks: the link's reader (fans messages out), the GCS heartbeat (1 Hz), the
vehicle monitor (mode, armed, landed state, attitude), the target source, the
status line, and the flight itself (connect, streams, GUIDED, arm, take off,
track, end). Every wait has a timeout, scaled to wall time by ``speedup``.

The control loop is clocked by the vehicle's LOCAL_POSITION_NED, requested at
the control rate: each new position is turned into a setpoint at once (the
latency is the law's compute time, not a timer's phase), on a drift-free
schedule in vehicle time (next_due += period). If positions stop coming for
``link_timeout_s`` the link is lost: the stream stops (ArduPilot's own
GUID_TIMEOUT then stops the vehicle) and the end action is attempted.

Reactions (each tested in tests/test_gcs_integration.py):

* pilot takes over (the mode leaves GUIDED): stop commanding at once, send
  nothing more, exit code 5;
* link lost: stop the stream, try the end action, exit code 3;
* target lost (no fresh sample for ``target_timeout_s``): stream a hold (zero
  velocity, or level attitude at thrust 0.5) and wait; after
  ``target_lost_end_s`` end the flight with the end action;
* Ctrl-C or SIGTERM: a stop setpoint, then the end action, logs, summary;
* end of the mission: a stop setpoint, then hold (LOITER) or land.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections import deque
import math
import signal
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import frames
from . import link as L
from .errors import ApfError, CommandRejected, LinkTimeout, PilotTookOver
from .law import LawParams, VehicleScales, track
from .offline import LOG_COLUMNS, log_row
from .runlog import CsvStream, RowLog

LIVE_COLUMNS = LOG_COLUMNS + ("vehicle_time_ms", "rx_to_tx_ms", "tx_mono_s")


WALL_FLOOR_S = 0.5  # no wall-clock timeout is shorter: a loaded machine stalls that long


def wall_timeout_s(vehicle_s: float, speedup: float) -> float:
    """A timeout given in vehicle seconds, as wall seconds at ``speedup``, never
    below WALL_FLOOR_S (or the vehicle time itself, if that is shorter)."""
    return max(vehicle_s / max(speedup, 1e-3), min(vehicle_s, WALL_FLOOR_S))


class Interrupted(ApfError):
    exit_code = 130


class TargetLost(ApfError):
    exit_code = 6


class SimulatorExited(ApfError):
    """The bundled apf-sim stopped: there is no vehicle any more."""

    exit_code = 3


@dataclass(frozen=True)
class FlightConfig:
    law: LawParams = LawParams()
    scales: VehicleScales = VehicleScales()
    output: str = "velocity"  # velocity | attitude
    rate_hz: float = 20.0
    takeoff_alt_m: float = 0.5
    end_action: str = "hold"  # hold | land
    vehicle_sysid: int = 1
    duration_s: float | None = None  # of tracking, vehicle time; None: the mission's, or until stopped
    speedup: float = 1.0  # the vehicle's time over wall time, for wall-clock timeouts
    heartbeat_timeout_s: float = 10.0  # wall
    link_timeout_s: float = 2.0  # vehicle time
    target_timeout_s: float = 1.0  # vehicle time
    target_lost_end_s: float = 10.0  # vehicle time
    status_line: bool = True


@dataclass
class VehicleView:
    """What the monitor task knows of the vehicle."""

    mode: int | None = None
    armed: bool = False
    landed_state: int = 0
    yaw_ned_rad: float | None = None
    attitude_mono: float = -math.inf  # when the last ATTITUDE arrived
    last_rx_mono: float = -math.inf
    home: tuple[float, float, float] | None = None
    prearm_ok: bool = False  # SYS_STATUS health has MAV_SYS_STATUS_PREARM_CHECK
    statustext: deque = field(default_factory=lambda: deque(maxlen=10))  # (arrival, text), newest last

    def recent_text(self, within_s: float = 2.0) -> str:
        """What the vehicle said lately (STATUSTEXT), to explain a refusal."""
        now = time.monotonic()
        return "; ".join(text for t, text in self.statustext if now - t <= within_s)


class Session:
    def __init__(self, link: L.Link, cfg: FlightConfig, target, trajectory=None, csv_path: Path | None = None) -> None:
        self.link, self.cfg, self.target, self.traj = link, cfg, target, trajectory
        self.csv = CsvStream(csv_path, LIVE_COLUMNS) if csv_path is not None else None
        self.view = VehicleView()
        self.rows = RowLog(LIVE_COLUMNS)
        self.stats: Counter[str] = Counter()
        self.stop_requested = False
        self.taken_over: str | None = None  # why someone else has the vehicle now
        self.peer_gone = lambda: None  # a bundled simulator's exit, as a reason, or None
        self.tracking = False
        self.airborne = False
        self.end_reason = "not started"
        self._wall = lambda vehicle_s: wall_timeout_s(vehicle_s, cfg.speedup)
        self._last_err = math.nan
        self._loop_hz = 0.0

    # --- background tasks ---------------------------------------------------------------
    async def heartbeat_loop(self) -> None:
        while True:
            self.link.heartbeat()
            await asyncio.sleep(1.0)

    def on_message(self, r: L.Received) -> None:
        """The monitor: a listener on the reader, so the view is never behind."""
        if r.sysid != self.cfg.vehicle_sysid:
            return
        self.view.last_rx_mono = r.rx_mono_s
        m = r.msg
        kind = r.type
        if kind == "HEARTBEAT":
            if m.type == L.mavlink.MAV_TYPE_GCS:
                return
            self.view.armed = bool(m.base_mode & L.ARMED_FLAG)
            self.view.mode = m.custom_mode
            if self.tracking and self.taken_over is None:  # a pilot (or anyone) took over
                if m.custom_mode != L.GUIDED:
                    self.taken_over = f"the vehicle left GUIDED (mode {m.custom_mode})"
                elif not self.view.armed:
                    self.taken_over = "the vehicle was disarmed"
        elif kind == "ATTITUDE":
            self.view.yaw_ned_rad = m.yaw
            self.view.attitude_mono = r.rx_mono_s
        elif kind == "SYS_STATUS":
            self.view.prearm_ok = bool(m.onboard_control_sensors_health & L.PREARM_CHECK)
        elif kind == "EXTENDED_SYS_STATE":
            self.view.landed_state = m.landed_state
        elif kind == "HOME_POSITION":
            self.view.home = L.home_position(m)
            if hasattr(self.target, "set_home"):
                self.target.set_home(*self.view.home)
        elif kind == "STATUSTEXT":
            self.view.statustext.append((r.rx_mono_s, str(m.text)))

    async def logger_loop(self) -> None:
        """The logger: stream the control-loop CSV and flush the .tlog twice a second."""
        try:
            while True:
                await asyncio.sleep(0.5)
                self.flush_logs()
        finally:
            self.flush_logs()

    def flush_logs(self) -> None:
        if self.csv is not None:
            self.csv.append(self.rows)
        if self.link.tlog is not None:
            self.link.tlog.flush()

    async def status_loop(self) -> None:
        if not (self.cfg.status_line and sys.stderr.isatty()):
            return
        while True:
            await asyncio.sleep(0.5)
            age_ms = (time.monotonic() - self.view.last_rx_mono) * 1000
            mode = {4: "GUIDED", 5: "LOITER", 9: "LAND", 17: "BRAKE", 0: "STABILIZE"}.get(self.view.mode,
                                                                                      str(self.view.mode))
            print(f"\r{mode:9} {'ARMED' if self.view.armed else 'disarmed':8} link {age_ms:6.0f} ms  "
                  f"error {self._last_err:5.2f} m  loop {self._loop_hz:5.1f} Hz ", end="", file=sys.stderr,
                  flush=True)

    # --- waiting, always with a timeout -------------------------------------------------
    def check(self) -> None:
        if (reason := self.peer_gone()) is not None:
            raise SimulatorExited(reason)
        if self.taken_over is not None:
            raise PilotTookOver(f"{self.taken_over}: apf-gcs stopped commanding")
        if self.stop_requested:
            raise Interrupted("interrupted")

    async def until(self, cond, vehicle_s: float, what: str) -> None:
        """Wait until cond() is true; the timeout is in vehicle seconds."""
        timeout = self._wall(vehicle_s) + 2.0
        deadline = time.monotonic() + timeout
        while not cond():
            self.check()
            if time.monotonic() > deadline:
                raise LinkTimeout(what, timeout)
            await asyncio.sleep(0.005)

    async def wait_heartbeat(self) -> None:
        t0 = time.monotonic()
        while self.view.mode is None:
            self.check()
            if time.monotonic() - t0 > self.cfg.heartbeat_timeout_s:
                raise LinkTimeout(f"a heartbeat from system {self.cfg.vehicle_sysid}", self.cfg.heartbeat_timeout_s)
            await asyncio.sleep(0.01)

    def cmd_timeout(self) -> float:
        return max(0.3, min(1.5, self._wall(1.0) + 0.2))

    # --- the flight ---------------------------------------------------------------------
    async def setup(self) -> None:
        sysid, t = self.cfg.vehicle_sysid, self.cmd_timeout()
        for name, hz in (("LOCAL_POSITION_NED", self.cfg.rate_hz), ("ATTITUDE", self.cfg.rate_hz),
                         ("EXTENDED_SYS_STATE", 2.0), ("SYS_STATUS", 1.0), ("HEARTBEAT", 1.0)):
            await self.link.set_message_interval(sysid, name, hz, timeout_s=t)
        with contextlib.suppress(CommandRejected, LinkTimeout):
            await self.link.request_message(sysid, "HOME_POSITION", timeout_s=t)

    async def take_off(self) -> None:
        sysid, t = self.cfg.vehicle_sysid, self.cmd_timeout()
        await self.link.set_mode(sysid, L.GUIDED, timeout_s=t)
        await self.until(lambda: self.view.mode == L.GUIDED, 3.0, "the vehicle to report GUIDED")
        await self.until(lambda: self.view.yaw_ned_rad is not None, 3.0, "the vehicle's ATTITUDE")
        # ArduCopter arms in GUIDED only once its EKF has a position (about 40 s after boot)
        await self.until(lambda: self.view.prearm_ok, 90.0, "the vehicle's pre-arm checks (SYS_STATUS)")
        await self.link.arm(sysid, timeout_s=t)
        await self.until(lambda: self.view.armed, 3.0, "the vehicle to report armed")
        await self.link.takeoff(sysid, self.cfg.takeoff_alt_m, timeout_s=t)
        self.airborne = True
        self.tracking = True  # from here on a mode change is a pilot taking over
        alt = self.cfg.takeoff_alt_m
        allowed_s = alt / 0.3 + 20.0  # vehicle seconds: a slow climb and some
        deadline_ms = None
        with self.link.subscribe(["LOCAL_POSITION_NED"], sysid, maxsize=4) as sub:
            while True:
                self.check()
                r = await sub.get(self._wall(self.cfg.link_timeout_s) + 1.0, "LOCAL_POSITION_NED during take-off")
                p_ned, _, _ = L.local_position(r.msg)
                if frames.ned_to_enu(p_ned)[2] >= alt - 0.05:
                    return
                deadline_ms = deadline_ms or r.msg.time_boot_ms + allowed_s * 1000.0
                if r.msg.time_boot_ms > deadline_ms:
                    raise LinkTimeout(f"the vehicle to reach {alt:g} m", allowed_s)

    def hold_setpoint(self, t_ms: int) -> None:
        """A stop: zero velocity, or level attitude holding altitude."""
        if self.cfg.output == "velocity":
            self.link.velocity_ned(self.cfg.vehicle_sysid, t_ms, (0.0, 0.0, 0.0), 0.0)
        else:
            q = frames.euler_to_quaternion(0.0, 0.0, self.view.yaw_ned_rad or 0.0)
            self.link.attitude(self.cfg.vehicle_sysid, t_ms, q, 0.0, 0.5)
        self.stats["hold_setpoints"] += 1

    def send_command(self, out, t_ms: int) -> None:
        s, sysid = self.cfg.scales, self.cfg.vehicle_sysid
        if self.cfg.output == "velocity":
            sp = out.velocity
            self.link.velocity_ned(sysid, t_ms, frames.enu_to_ned(sp.velocity_enu_m_s),
                                   frames.yaw_rate_enu_to_ned(sp.yaw_rate_enu_rad_s))
        else:
            c = out.commands
            roll, pitch = frames.tilt_flu_to_mavlink(c.roll * s.roll_angle_rad, c.pitch * s.pitch_angle_rad)
            q = frames.euler_to_quaternion(roll, pitch, self.view.yaw_ned_rad)
            self.link.attitude(sysid, t_ms, q, frames.yaw_rate_enu_to_ned(c.yaw_rate * s.yaw_rate_rad_s),
                               0.5 + 0.5 * c.vertical)
        self.stats["setpoints"] += 1

    async def track(self) -> str:
        cfg = self.cfg
        period_ms = 1000.0 / cfg.rate_hz
        next_due = None
        t0_ms = None
        lost_since_ms = None
        duration_s = cfg.duration_s if cfg.duration_s is not None else (
            self.traj.duration_s if self.traj is not None else math.inf)
        ticks_ms: deque[int] = deque(maxlen=21)  # for the status line's loop rate
        with self.link.subscribe(["LOCAL_POSITION_NED"], cfg.vehicle_sysid, maxsize=4) as sub:
            while True:
                self.check()
                r = await sub.get(self._wall(cfg.link_timeout_s), "LOCAL_POSITION_NED (link lost)")
                self.check()  # the reader may have seen a mode change while this position waited
                t_ms = r.msg.time_boot_ms
                if next_due is not None and t_ms + 0.25 * period_ms < next_due:
                    continue  # faster than our rate: skip
                next_due = (next_due or t_ms) + period_ms
                if next_due < t_ms:
                    next_due = t_ms + period_ms  # a gap: resume the schedule from now
                if t0_ms is None:
                    t0_ms = t_ms
                    if hasattr(self.target, "start"):
                        self.target.start(t_ms / 1000.0)
                mission_t = (t_ms - t0_ms) / 1000.0
                if mission_t >= duration_s:
                    return "mission complete"
                now = time.monotonic()
                if now - self.view.attitude_mono > self._wall(cfg.link_timeout_s):
                    raise LinkTimeout("ATTITUDE (link lost)", self._wall(cfg.link_timeout_s))
                p_ned, v_ned, _ = L.local_position(r.msg)
                pos, vel = frames.ned_to_enu(p_ned), frames.ned_to_enu(v_ned)
                yaw = frames.yaw_ned_to_enu(self.view.yaw_ned_rad)
                sample = self.target.sample(t_ms / 1000.0, now)
                if sample is None:
                    self.hold_setpoint(t_ms)
                    lost_since_ms = lost_since_ms if lost_since_ms is not None else t_ms
                    self.stats["target_lost_ticks"] += 1
                    if (t_ms - lost_since_ms) / 1000.0 > cfg.target_lost_end_s:
                        return "target lost"
                    continue
                lost_since_ms = None
                out = track(pos, yaw, sample.position_enu_m, sample.velocity_enu_m_s, cfg.law, cfg.scales)
                self.send_command(out, t_ms)
                tx = time.monotonic()
                row = log_row(mission_t, sample.position_enu_m, sample.velocity_enu_m_s, pos, vel, yaw, out)
                self.rows.append(row + [t_ms, (tx - r.rx_mono_s) * 1000.0, tx])
                self._last_err = row[-1]  # log_row ends with the tracking error
                ticks_ms.append(t_ms)
                if len(ticks_ms) > 1 and ticks_ms[-1] > ticks_ms[0]:
                    self._loop_hz = (len(ticks_ms) - 1) / ((ticks_ms[-1] - ticks_ms[0]) / 1000.0)  # vehicle time

    async def end(self) -> None:
        """Stop, then hold or land. Best effort: errors are reported, not raised."""
        self.tracking = False
        sysid, t = self.cfg.vehicle_sysid, self.cmd_timeout()
        if self.taken_over is not None:
            return  # never fight the pilot
        if not self.airborne:
            if self.view.armed:  # armed on the ground and going nowhere: disarm
                with contextlib.suppress(ApfError):
                    await self.link.command(sysid, L.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, timeout_s=t,
                                            name="DISARM")
            return
        t_ms = int(self.rows.value(-1, "vehicle_time_ms")) if len(self.rows) else 0
        for _ in range(3):
            self.hold_setpoint(t_ms)
        try:
            if self.cfg.end_action == "land":
                await self.link.set_mode(sysid, L.LAND, timeout_s=t)
                self.stop_requested = False
                await self.until(lambda: not self.view.armed, self.cfg.takeoff_alt_m / 0.4 + 30.0,
                                 "the vehicle to land and disarm")
            else:
                await self.link.set_mode(sysid, L.LOITER, timeout_s=t)
        except ApfError as exc:
            self.stats["end_action_failed"] += 1
            print(f"apf-gcs: warning: end action {self.cfg.end_action} failed: {exc}", file=sys.stderr)

    async def flight(self) -> str:
        try:
            await self.wait_heartbeat()
            await self.setup()
            await self.take_off()
            reason = await self.track()
        except Interrupted:
            reason = "interrupted"
        except PilotTookOver:
            self.end_reason = "pilot took over"
            raise
        except (LinkTimeout, SimulatorExited) as exc:
            self.end_reason = "link lost" if self.airborne else "no vehicle"
            gone = self.peer_gone()
            if gone is not None:  # no vehicle left to command: say why, try nothing
                raise SimulatorExited(gone) from None
            await self.end()
            raise exc
        except CommandRejected as exc:
            self.end_reason = f"refused: {exc.command} {exc.result}"
            await asyncio.sleep(0.05)  # the STATUSTEXT that explains it follows the ACK
            detail = exc.detail or self.view.recent_text()
            await self.end()
            raise CommandRejected(exc.command, exc.result, detail) from None
        self.end_reason = reason
        await self.end()
        return reason

    async def run(self) -> str:
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, self.request_stop)
        self.link.add_listener(self.on_message)
        try:
            async with asyncio.TaskGroup() as tg:
                background = [tg.create_task(c) for c in (self.link.run_reader(), self.heartbeat_loop(),
                                                          self.target.run(), self.logger_loop(), self.status_loop())]
                flight = tg.create_task(self.flight())
                flight.add_done_callback(lambda _: [b.cancel() for b in background])
        except* ApfError as group:
            raise group.exceptions[0] from None
        finally:
            for sig in (signal.SIGINT, signal.SIGTERM):
                loop.remove_signal_handler(sig)
            if self.cfg.status_line and sys.stderr.isatty():
                print(file=sys.stderr)
        return flight.result()

    def request_stop(self) -> None:
        self.stop_requested = True

    # --- results ------------------------------------------------------------------------
    def log_array(self) -> np.ndarray:
        return self.rows.array()


def write_logs(session: Session, log_dir: Path, name: str, tracking_from_s: float) -> dict:
    """The CSV, the figure and the summary of a flight; returns the summary."""
    from .offline import metrics
    from .runlog import write_figure

    log = session.log_array()
    summary = {"mission": name, "end_reason": session.end_reason}
    if session.csv is not None:
        session.flush_logs()
        session.csv.close()
        summary["csv"] = str(session.csv.path)
    if len(log):
        png_path = write_figure(log_dir, name, log, tracking_from_s)
        m = metrics(log[:, : len(LOG_COLUMNS)], tracking_from_s)
        lat = log[:, LIVE_COLUMNS.index("rx_to_tx_ms")]
        summary.update(m.as_dict())
        summary.update(png=str(png_path), latency_ms_median=float(np.median(lat)),
                       latency_ms_p99=float(np.percentile(lat, 99)))
    summary.update(setpoints=session.stats["setpoints"], hold_setpoints=session.stats["hold_setpoints"],
                   target_stats=dict(session.target.stats), link_stats=dict(session.link.stats))
    if session.link.tlog:
        summary["tlog"] = str(session.link.tlog.path)
    return summary
