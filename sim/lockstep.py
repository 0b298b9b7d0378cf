"""Lockstep: the simulator's half of a handshake that lets the controller set the pace.

After every physics step whose telemetry went out, the simulator sends a TIMESYNC request last (tc1 0, ts1
its own time in ns: the standard message, whose answer echoes ts1) and waits, handling what comes meanwhile,
until the controller answers it: so every command and setpoint that the controller made of that step's
telemetry is in before the next step is taken, and the same command gives the same flight, however busy the
machine. A step that sent nothing needs no answer. ``--speedup`` is then a cap, and ``max`` none.

The anchors: PX4 SITL's lockstep, whose simulator waits for the actuator outputs of each step before the
next (HIL_ACTUATOR_CONTROLS after HIL_SENSOR), and ArduPilot SITL's JSON physics interface, where the
autopilot's servo packet carries a frame count that the physics answers with its state. Here the roles are
those of a vehicle and its companion: the vehicle waits for the companion.

It waits at most ``timeout_s`` of wall time (then it goes on with the last setpoint, and counts
``lockstep_timeouts``). Until the controller has answered once it waits ``first_timeout_s``; a controller that
never answers (one that does not know this handshake) turns lockstep off after that, counted
(``lockstep_unanswered``), and the simulator runs paced as without it.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from typing import Any, Protocol
from collections.abc import Callable

from apf_gcs.mavlink.dialect import mavlink


class Stepped(Protocol):
    """What lockstep takes of the simulator it paces (``bridge.Bridge`` is one): its vehicle, ship and
    telemetry to step, its link to drain and wait on, and its counters."""

    vehicle: Any  # .dt_s, .t_s, .step() -> a STATUSTEXT or None
    ship: Any  # .step(dt)
    telemetry: Any  # .stats["tx"], .send_due()
    mav: Any  # the MAVLink encoder: .timesync_send, .total_packets_sent
    speedup: float
    stopping: bool
    stats: Counter
    watchdog: Callable[[], bool] | None

    def statustext(self, text: str, severity: int) -> None: ...

    def drain(self) -> None: ...

    def wait_readable(self, timeout_s: float) -> None: ...

MAX_EXCHANGES = 20  # of one step (each the answer to what the simulator said in the one before)
RESEND_FIRST_S = 1.0  # until the controller has answered once, the request again this often (wall seconds)


class Lockstep:
    def __init__(self, bridge: Stepped, timeout_s: float = 1.0, first_timeout_s: float = 30.0) -> None:
        self.bridge, self.timeout_s, self.first_timeout_s = bridge, timeout_s, first_timeout_s
        self.on = True
        self.engaged = False  # the controller has answered once
        self.awaiting_ns: int | None = None

    def run(self, duration_s: float | None) -> None:
        """The bridge's loop in lockstep: one step at a time, each whose telemetry went out handed over, no faster
        than the bridge's ``speedup`` (``inf``: as fast as the handshake goes). Returns when stopped, at the
        duration, or when the controller never answered (``on`` then False: the bridge paces as without it)."""
        b = self.bridge
        dt = b.vehicle.dt_s
        wall_step = dt / b.speedup if math.isfinite(b.speedup) else 0.0
        next_wall = next_watch = time.monotonic()
        while not b.stopping and self.on:
            now = time.monotonic()
            if b.watchdog is not None and now >= next_watch:
                next_watch = now + 1.0
                if not b.watchdog():
                    b.stats["watchdog_stop"] += 1
                    b.stopping = True
                    break
            if (text := b.vehicle.step()) is not None:
                b.statustext(text, mavlink.MAV_SEVERITY_INFO)
            b.ship.step(dt)
            sent = b.telemetry.stats["tx"]
            b.telemetry.send_due()
            if b.telemetry.stats["tx"] != sent:
                self.hand_over()
            else:
                b.drain()
            if duration_s is not None and b.vehicle.t_s >= duration_s:
                b.stopping = True
                break
            next_wall = max(next_wall + wall_step, time.monotonic() - wall_step)  # behind the cap: no burst
            if (wait := next_wall - time.monotonic()) > 0:
                b.wait_readable(wait)

    def answered(self, ts1_ns: int) -> None:
        """A TIMESYNC answer (tc1 not 0) of the controller's."""
        if self.awaiting_ns is not None and ts1_ns == self.awaiting_ns:
            self.awaiting_ns = None
            self.engaged = True

    def hand_over(self) -> None:
        """This step's telemetry is out: ask for the answer, and wait for it (handling what comes). What the
        simulator said meanwhile (a command's ACK, a PARAM_VALUE) is handed over too, until a wait has had
        nothing to say: so the controller's reply to it is in before the next step as well."""
        b = self.bridge
        t_ns = int(round(b.vehicle.t_s * 1e9))
        for n in range(MAX_EXCHANGES):
            before = b.mav.total_packets_sent
            if not self._exchange(t_ns + n) or b.mav.total_packets_sent == before + 1:
                return  # (only the request itself went out)

    def _exchange(self, ts1_ns: int) -> bool:
        """One request and its answer; False if none came."""
        b = self.bridge
        b.mav.timesync_send(0, ts1_ns)
        self.awaiting_ns = ts1_ns
        sent_s = time.monotonic()
        deadline = sent_s + (self.timeout_s if self.engaged else self.first_timeout_s)
        while True:
            b.drain()
            now = time.monotonic()
            left = deadline - now
            if self.awaiting_ns is None or left <= 0 or b.stopping:
                break
            if not self.engaged and now - sent_s >= RESEND_FIRST_S:  # (a listening link's first request went to
                sent_s = now  # nobody: the controller's first heartbeat is what tells it where to send)
                b.mav.timesync_send(0, ts1_ns)
            b.wait_readable(min(left, 0.05))
        if self.awaiting_ns is None:
            b.stats["lockstep_exchanges"] += 1
            return True
        self.awaiting_ns = None
        if self.engaged:
            b.stats["lockstep_timeouts"] += 1  # on with the last setpoint
        else:
            b.stats["lockstep_unanswered"] += 1
            self.on = False
        return False
