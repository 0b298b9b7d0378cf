"""What every phase of a flight is: a small class with its own timeout, its own
exit reason (the error it raises), and, where it streams, its own setpoint.

The coordinator (``flight.machine.Flight``) owns the shared parts (the
vehicle's state, the one command in flight, the setpoint stream, the outbox)
and chains the phases of its plan; a phase reads and uses them through it,
and moves the flight on with ``flight.advance(now)`` or by raising an
:class:`~apf_gcs.core.errors.ApfError`, which ends it (``flight.finish``).
"""

from __future__ import annotations

import enum
import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..machine import Flight


class Phase(enum.Enum):
    """Where a flight is, as the status line and the summary name it."""

    CONNECTING = "connecting"
    CONFIGURING = "asking for telemetry"
    READYING = "getting ready"
    PRESTREAMING = "streaming setpoints"
    SWITCHING = "switching mode"
    ARMING = "arming"
    TAKING_OFF = "taking off"
    TRACKING = "tracking"
    HOLDING = "holding"
    RETURNING = "returning"
    LANDING = "landing"
    LANDING_ON_TARGET = "landing on the target"
    DONE = "done"


class Step:
    """One phase. ``applies`` says whether it is part of this flight's plan at all."""

    phase: Phase
    watches_link = False  # LOCAL_POSITION_NED and ATTITUDE must keep coming (tick's link check)
    setup = False  # its commands are retried until the readiness deadline (a lossy link delays, never ends)
    ending = False  # one of the end's phases (no stop request, no link check, no takeover watch)
    armed_matters = False  # a disarm now is someone else's doing (the takeover watch)
    guarded = False  # the envelope acts (flight/guard.py): the vehicle fence, the watchdog, the battery

    def __init__(self, flight: Flight) -> None:
        self.f = flight
        self.detail = ""  # what it waits for, for the status line
        self.deadline_s = math.inf  # of its wait (wall)

    @classmethod
    def applies(cls, flight: Flight) -> bool:
        return True

    def enter(self, now: float) -> None:
        """It has just begun."""

    def step(self, now: float) -> None:
        """Advance as far as what has been seen allows."""

    def disarmed(self, now: float) -> bool:
        """The HEARTBEAT shows the vehicle disarmed while ``armed_matters``: does this phase
        take it in its stride (True), or is it someone else's doing, a takeover (False)?"""
        return False

    def setpoint(self, t_ms: int, now: float) -> None:
        """A setpoint is due (only called when ``streams``)."""
        self.f.stream.hold(t_ms)

    @property
    def streams(self) -> bool:
        """Does the vehicle get setpoints in this phase?"""
        return False

    def streams_before_mode(self) -> bool:
        """PX4 takes OFFBOARD only while setpoints already flow: from the prestream on, they do."""
        return self.f.profile is not None and self.f.profile.stream_before_mode
