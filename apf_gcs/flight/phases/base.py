"""What every phase of a flight is: a small class with its own timeout, its own
exit reason (the error it raises), and, where it streams, its own setpoint.

The coordinator (``flight.machine.Flight``) owns the shared parts (the
vehicle's state, the one command in flight, the setpoint stream, the outbox)
and chains the phases of its plan. A phase sees them through the read-only
port ``flight.ports.FlightView``; it tells the machine what it found
(``flight.tell(fact)``), and *returns* where the flight goes next (a
``ports.Next``: on along the plan, into a given phase, the end) or raises an
:class:`~apf_gcs.core.errors.ApfError`, which ends the flight. The machine alone
applies either.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from ..ports import Phase

if TYPE_CHECKING:
    from ..ports import FlightView, Next

__all__ = ["Phase", "Step"]


class Step:
    """One phase. ``applies`` says whether it is part of this flight's plan at all."""

    phase: Phase
    watches_link = False  # LOCAL_POSITION_NED and ATTITUDE must keep coming (tick's link check)
    setup = False  # its commands are retried until the readiness deadline (a lossy link delays, never ends)
    ending = False  # one of the end's phases (no stop request, no link check, no takeover watch)
    armed_matters = False  # a disarm now is someone else's doing (the takeover watch)
    guarded = False  # the envelope acts (flight/guard.py): the vehicle fence, the watchdog, the battery

    def __init__(self, flight: FlightView) -> None:
        self.f = flight
        self.detail = ""  # what it waits for, for the status line
        self.deadline_s = math.inf  # of its wait (wall)

    @classmethod
    def applies(cls, flight: FlightView) -> bool:
        return True

    def enter(self, now: float) -> None:
        """It has just begun."""

    def step(self, now: float) -> Next | None:
        """Advance as far as what has been seen allows; where the flight goes next (None: it stays here)."""
        return None

    def disarmed(self, now: float) -> Next | None:
        """The HEARTBEAT shows the vehicle disarmed while ``armed_matters``: None if it is someone else's
        doing (a takeover), or where this phase goes on, taking it in its stride."""
        return None

    def setpoint(self, t_ms: int, now: float) -> Next | None:
        """A setpoint is due (only called when ``streams``); where the flight goes next (None: it stays here)."""
        self.f.stream.hold(t_ms)
        return None

    @property
    def streams(self) -> bool:
        """Does the vehicle get setpoints in this phase?"""
        return False

    def streams_before_mode(self) -> bool:
        """PX4 takes OFFBOARD only while setpoints already flow: from the prestream on, they do."""
        return self.f.profile is not None and self.f.profile.stream_before_mode
