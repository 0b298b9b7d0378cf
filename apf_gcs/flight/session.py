"""The asyncio adapter around the flight state machine (``flight.py``).

It owns what the machine must not: the link, the clock, the tasks and the
files. Tasks, in one ``asyncio.TaskGroup``: the link's reader (each message
is decoded and handed to the machine at once, so a new position becomes a
setpoint within the same wake-up), the ticker (the machine's timeouts,
retries and GCS heartbeat, every TICK_S), the target source, the vehicle's
own pose feed and its forwarder (``--vehicle-pose``), the logger and the
status line. The machine's actions are carried out as soon as it leaves
them. Ctrl-C and SIGTERM ask the machine to end the flight its own way.
"""

from __future__ import annotations

import asyncio
import math
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from apf_gcs.core.errors import ApfError, SimulatorExited
from apf_gcs.core.metrics import LOG_COLUMNS
from apf_gcs.mavlink import link as L
from apf_gcs.mavlink.decode import decode

from .actions import (SETPOINTS, LogRow, Outcome, Say, SendAttitude, SendCommand, SendHeartbeat,
                      SendParamRead, SendParamSet, SendVelocity)
from .config import FlightConfig
from .machine import Flight, Phase
from .pose import PoseForwarder
from .rowlog import CsvStream, RowLog
from .shown import LIVE_COLUMNS, Recorder, Shown

__all__ = ["LIVE_COLUMNS", "Session"]

TICK_S = 0.02  # wall seconds between the machine's ticks
LOCKSTEP_STUCK_WALL_S = 10.0  # in lockstep, a simulator that hands over no step for this long has stopped
FLUSH_VEHICLE_MS = 1000.0  # the CSV and .tlog are flushed every vehicle second (and every LOG_WALL_S)
LOG_WALL_S = 0.5
SUMMARY_WALL_S = 2.0  # the summary so far is rewritten this often (a kill -9 leaves it)
DRAIN_BEFORE_TICK = 20_000  # messages read before a tick judges timeouts: a full UDP buffer, and bounded


class Session:
    """One live flight: a Flight machine driven over a Link."""

    def __init__(self, link: L.Link, cfg: FlightConfig, target, trajectory_duration_s: float | None = None,
                 csv_path: Path | None = None, status_line: bool = True, quiet: bool = False, pose=None,
                 pose_origin: tuple[float, float, float] = (0.0, 0.0, 0.0), signals: bool = True,
                 lockstep: bool = False) -> None:
        self.link, self.cfg, self.target = link, cfg, target
        self.signals = signals  # Ctrl-C and SIGTERM end this flight (False: its caller handles them, a formation)
        self.flight = Flight(cfg, target, trajectory_duration_s, pose=pose)
        # the vehicle's own pose (--vehicle-pose), forwarded to the autopilot as each sample comes
        self.pose = (PoseForwarder(pose, link, self.flight, cfg.vehicle_sysid, cfg.speedup, pose_origin)
                     if pose is not None else None)
        self.csv = CsvStream(csv_path, LIVE_COLUMNS) if csv_path is not None else None
        self.rows = RowLog(LIVE_COLUMNS)
        self.status_line = status_line and not quiet and sys.stderr.isatty()
        self.quiet = quiet
        self.peer_gone: Callable[[], str | None] = lambda: None  # a bundled simulator's exit, as a reason
        self.progress: Callable[[], None] = lambda: None  # writes the summary so far (set by the caller)
        self.figure_format = "png"
        self._done = asyncio.Event()
        self._flushed_vehicle_ms = -math.inf
        self._dropped = 0  # setpoints dropped since the last one sent (the schedule's)
        # lockstep with the bundled simulator (apf_sim's sim/lockstep.py): each of its steps ends in a TIMESYNC
        # request, answered once what the machine made of that step has gone out. The machine's clock is then the
        # vehicle's (the newest step's time): every timeout runs in vehicle time, and nothing depends on how
        # busy this machine is (its configuration's speed-up is 1)
        self.lockstep = lockstep
        self._handovers: list[int] = []  # ts1 of the steps to answer
        self._vclock_s = 0.0
        self._vclock_wall_s = time.monotonic()
        self._handed = False  # a step was handed over
        self._hello_wall_s = -math.inf  # the wall time of the last heartbeat sent before the first step
        self.barrier = None  # a formation's (flight/barrier.py): it answers the steps, all simulators together
        self.shown: Shown | None = None  # a recording's (flight/shown.py), set with ``record``

    @property
    def stats(self):
        return self.flight.stats

    @property
    def end_reason(self) -> str:
        return self.flight.outcome.reason if self.flight.outcome is not None else "not started"

    # --- driving the machine ---------------------------------------------------------
    def now(self, wall_s: float) -> float:
        """The machine's clock: the wall's, or in lockstep the vehicle's."""
        return self._vclock_s if self.lockstep else wall_s

    def on_message(self, r: L.Received) -> None:
        """A listener on the reader: every message of the vehicle's system, decoded."""
        if r.sysid != self.cfg.vehicle_sysid:
            return
        if self.lockstep and r.msg.get_type() == "TIMESYNC" and r.msg.tc1 == 0:  # a step handed over
            self._handovers.append(r.msg.ts1)
            self._vclock_s, self._vclock_wall_s, self._handed = r.msg.ts1 / 1e9, r.rx_mono_s, True
            self.flight.tick(self._vclock_s)  # the step's time passes here, never between two steps
            return
        ev = decode(r.msg)
        if ev is not None:
            self.flight.handle(ev, r.sysid, r.compid, self.now(r.rx_mono_s))

    def on_batch_end(self) -> None:
        """The messages of one wake-up are in: act, with one setpoint, the newest."""
        self.execute(newest_setpoint_only=True)

    def execute(self, newest_setpoint_only: bool = False) -> None:
        """Carry out what the machine asked for, in order.

        With ``newest_setpoint_only`` only the setpoints of the newest vehicle time go out: each
        replaces the one before, so after a stall of this process the backlog's stale setpoints
        are dropped (a burst for one moment, such as the stop at the end, is kept whole).
        """
        f = self.flight
        sysid, compid = self.cfg.vehicle_sysid, f.v.compid or 1
        actions = f.take_outbox()
        newest_ms = max((a.time_boot_ms for a in actions if isinstance(a, SETPOINTS)), default=0)
        sent = 1.0  # of the newest setpoint: its log row follows it
        for a in actions:
            if newest_setpoint_only and isinstance(a, SETPOINTS) and a.time_boot_ms < newest_ms:
                f.stats["setpoints_superseded"] += 1  # computed from an older position of the same read
                self._dropped += 1
                sent = 0.0
            elif isinstance(a, SendVelocity):
                self.link.setpoints.velocity_ned(sysid, a.time_boot_ms, a.velocity_ned_m_s, a.yaw_rate_ned_rad_s,
                                                 compid)
                sent = 1.0
                f.sent(a.time_boot_ms, self._dropped)
                self._dropped = 0
            elif isinstance(a, SendAttitude):
                self.link.setpoints.attitude(sysid, a.time_boot_ms, a.q_wxyz, a.body_yaw_rate_rad_s, a.thrust, compid)
                sent = 1.0
                f.sent(a.time_boot_ms, self._dropped)
                self._dropped = 0
            elif isinstance(a, LogRow):
                tx = time.monotonic()
                # (in lockstep the vehicle waits for each setpoint: the wall's latency is no part of the flight,
                # and 0 keeps the CSV the same from run to run)
                row = a.values + ([sent, 0.0, 0.0] if self.lockstep else [sent, (tx - a.rx_mono_s) * 1000.0, tx])
                self.rows.append(row)
                vehicle_ms = a.values[len(LOG_COLUMNS)]
                if sent and not self.lockstep:
                    f.sent(int(vehicle_ms), answer_wall_s=tx - a.rx_mono_s)
                if self.shown is not None:
                    self.shown.row(row, vehicle_ms)
                if vehicle_ms - self._flushed_vehicle_ms >= FLUSH_VEHICLE_MS:  # at any speed-up
                    self._flushed_vehicle_ms = vehicle_ms
                    self.flush_logs()
            elif isinstance(a, SendCommand):
                self.link.commands.send(sysid, compid, a.command, a.params, a.confirmation)
            elif isinstance(a, SendHeartbeat):
                self.link.heartbeat()
            elif isinstance(a, SendParamRead):
                self.link.params.request(sysid, compid, a.name)
            elif isinstance(a, SendParamSet):
                self.link.params.set(sysid, compid, a.name, a.value)
            elif isinstance(a, Say):
                if a.warning or not self.quiet:
                    self._print_line(f"apf-gcs: {a.text}")
                if self.shown is not None:
                    self.shown.said(a.text)
        if self.shown is not None:
            self.shown.woke(self.end_reason)
        if self.barrier is not None:  # after what the machine made of the step: the simulator takes the next
            self.barrier.release()
        else:
            self.answer_through(math.inf)
        if f.phase is Phase.DONE:
            self._done.set()

    def record(self, recorder: Recorder, scene_path: list | None = None) -> Shown:
        """Show the flight to a recording (``recorder``), with the mission's path (ENU m) in its scene."""
        self.shown = Shown(recorder, self.flight, scene_path or [])
        return self.shown

    # --- lockstep, as a formation's barrier sees it (flight/barrier.py: Stepped) ---------------
    @property
    def vehicle_clock_s(self) -> float | None:
        return self._vclock_s if self._handed else None

    @property
    def last_handover_wall_s(self) -> float:
        return self._vclock_wall_s

    @property
    def flying(self) -> bool:
        return self.lockstep and not self._done.is_set() and self.flight.phase is not Phase.DONE

    def answer_through(self, t_s: float) -> None:
        """Answer every step handed over up to vehicle time ``t_s``: its simulator takes the next."""
        keep = []
        for ts1 in self._handovers:
            if ts1 / 1e9 <= t_s:
                self.link.timesync_answer(ts1)
            else:
                keep.append(ts1)
        self._handovers = keep

    async def ticker(self) -> None:
        f = self.flight
        f.start(self.now(time.monotonic()))
        self.execute()
        while not self._done.is_set():
            if (reason := self.peer_gone()) is not None:
                f.abort(SimulatorExited(reason))
            elif self.lockstep and time.monotonic() - self._vclock_wall_s > LOCKSTEP_STUCK_WALL_S:
                f.abort(SimulatorExited(f"the simulator handed over no step for {LOCKSTEP_STUCK_WALL_S:g} s"))
            else:
                # judge timeouts on the newest data: after a stall of this process the
                # socket holds what the vehicle sent meanwhile (the reader may not have run yet)
                self.link.drain(limit=DRAIN_BEFORE_TICK)
                if not self.lockstep:  # (in lockstep the machine's time passes with each step handed over)
                    f.tick(time.monotonic())
                elif not self._handed and time.monotonic() - self._hello_wall_s >= 1.0:
                    # until the first step, a heartbeat on the wall's clock: a simulator listening (udpin,
                    # --connect --lockstep) learns from it where to send its steps
                    self._hello_wall_s = time.monotonic()
                    self.link.heartbeat()
            self.execute()
            try:
                await asyncio.wait_for(self._done.wait(), TICK_S)
            except TimeoutError:
                pass

    # --- background tasks ------------------------------------------------------------
    async def logger_loop(self) -> None:
        """Stream the control-loop CSV and flush the .tlog (twice a wall second, besides every
        vehicle second); rewrite the summary so far every SUMMARY_WALL_S."""
        next_summary = time.monotonic() + SUMMARY_WALL_S
        try:
            while True:
                await asyncio.sleep(LOG_WALL_S)
                self.flush_logs()
                if time.monotonic() >= next_summary:
                    next_summary += SUMMARY_WALL_S
                    self.progress()
        finally:
            self.flush_logs()

    def flush_logs(self) -> None:
        if self.csv is not None:
            self.csv.append(self.rows)
        if self.link.tlog is not None:
            self.link.tlog.flush()

    def status_text(self) -> str:
        f = self.flight
        phase = f.phase.value
        if f.phase is Phase.TRACKING and f.tracking_time_s is not None:
            phase = f"tracking {f.tracking_time_s:5.1f}/{f.duration_s:g} s"
        elif f.phase in (Phase.CONNECTING, Phase.READYING) and f.detail:
            phase = f"waiting for {f.detail}"
        elif f.detail:
            phase = f"{phase}: {f.detail}"
        alt = f"{f.v.position_enu_m[2]:5.2f} m" if f.v.position_enu_m is not None else "  -  "
        err = f"err {f.stream.last_error_m:4.2f} m " if math.isfinite(f.stream.last_error_m) else ""
        text = f.v.last_text[:40]
        return (f"{f.mode_name:9} {'ARMED' if f.v.armed else 'disarmed':8} alt {alt} {err}{phase}"
                + (f" | {text}" if text else ""))

    def _print_line(self, line: str) -> None:
        if self.status_line:
            print("\r\x1b[K", end="", file=sys.stderr)
        print(line, file=sys.stderr, flush=True)

    async def status_loop(self) -> None:
        if not self.status_line:
            return
        while True:
            await asyncio.sleep(0.25)
            print(f"\r\x1b[K{self.status_text()}", end="", file=sys.stderr, flush=True)

    # --- the whole flight --------------------------------------------------------------
    async def run(self) -> Outcome:
        loop = asyncio.get_running_loop()
        signals = (signal.SIGINT, signal.SIGTERM) if self.signals else ()
        for sig in signals:
            loop.add_signal_handler(sig, self.flight.request_stop)
        self.link.add_listener(self.on_message, self.on_batch_end)
        try:
            async with asyncio.TaskGroup() as tg:
                tasks = [self.link.run_reader(), self.target.run(), self.logger_loop(), self.status_loop()]
                if self.pose is not None:
                    tasks.append(self.pose.run())
                background = [tg.create_task(c) for c in tasks]
                ticker = tg.create_task(self.ticker())
                ticker.add_done_callback(lambda _: [b.cancel() for b in background])
        except* ApfError as group:
            raise group.exceptions[0] from None
        finally:
            for sig in signals:
                loop.remove_signal_handler(sig)
            if self.status_line:
                print("\r\x1b[K" + self.status_text(), file=sys.stderr)
        if self.flight.outcome is None:
            raise RuntimeError("the flight's tasks ended before the flight did")
        return self.flight.outcome

    def log_array(self) -> np.ndarray:
        """The whole control-loop log: from the CSV when streaming to one, else from memory."""
        if self.csv is not None:
            self.flush_logs()
            return self.csv.read(len(LIVE_COLUMNS))
        return self.rows.array()
