"""A formation's bundled simulators in lockstep, stepping together.

Each simulator hands its steps over to its own session (``sim/lockstep.py``: a TIMESYNC request after the step's
telemetry, answered once what the machine made of it has gone out). Alone, each would then run at its own
controller's pace, and their clocks would drift apart. The barrier answers a step only once every simulator
still flying has handed over one at least as late: no vehicle's time runs ahead of another's by more than a
telemetry period, and the slowest vehicle's time is the formation's clock (``clock_s``), which the hub and the
conductor run on.

A session takes part while its flight runs and its simulator hands over steps: one that handed over nothing
for ``STRAGGLER_WALL_S`` of wall time (``FIRST_WALL_S`` before its first, while it boots) is left out, so that a
stopped simulator stops nobody else (its own flight ends on its own lockstep watch).
"""

from __future__ import annotations

import math
import time
from typing import Protocol

STRAGGLER_WALL_S = 1.0
FIRST_WALL_S = 30.0  # the simulator's own wait for its first answer (sim/lockstep.py: first_timeout_s)


class Stepped(Protocol):
    """What the barrier needs of a session."""

    @property
    def vehicle_clock_s(self) -> float | None: ...  # its newest step handed over (None: none yet)

    @property
    def last_handover_wall_s(self) -> float: ...

    @property
    def flying(self) -> bool: ...

    def answer_through(self, t_s: float) -> None: ...  # answer every step handed over up to t_s


class StepBarrier:
    def __init__(self) -> None:
        self.members: list[Stepped] = []
        self.clock_s = 0.0  # the formation's: the slowest member's newest step
        self.stragglers = 0  # members left out, counted once each
        self._left: set[int] = set()

    def join(self, member: Stepped) -> None:
        self.members.append(member)

    def _taking_part(self, k: int, m: Stepped, wall_s: float) -> bool:
        if not m.flying or k in self._left:
            return False
        grace = FIRST_WALL_S if m.vehicle_clock_s is None else STRAGGLER_WALL_S
        if wall_s - m.last_handover_wall_s > grace:
            self._left.add(k)
            self.stragglers += 1
            return False
        return True

    def release(self) -> None:
        """Answer what every member may take now (each session calls it where it would answer its own)."""
        wall_s = time.monotonic()
        part = [m for k, m in enumerate(self.members) if self._taking_part(k, m, wall_s)]
        clocks = [m.vehicle_clock_s for m in part]
        slowest = -math.inf if any(c is None for c in clocks) else min((c for c in clocks if c is not None),
                                                                        default=math.inf)
        if math.isfinite(slowest):
            self.clock_s = max(self.clock_s, slowest)
        for m in self.members:
            m.answer_through(slowest if m in part else math.inf)
