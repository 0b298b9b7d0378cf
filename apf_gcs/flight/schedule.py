"""The control schedule as the vehicle lives it: how often a setpoint was late, the longest time it flew
on an old one, and the stalls of our own loop, all in vehicle time.

A real autopilot does not wait for us. When this process stalls (a busy CPU, a blocked write, a long
garbage collection), the vehicle flies on its last setpoint: a velocity it keeps, or an attitude it holds,
which on a multirotor is an acceleration. Two things follow here:

* **Judged, sent by sent.** The session tells the machine each setpoint that went out
  (``Flight.sent``), with its vehicle time and how many it dropped before it (computed from a backlog of
  positions read at once, each replaced by a newer one). A gap longer than 1.5 periods over which
  setpoints were dropped is a late period of ours; a gap with nothing dropped is the link's (no position
  came: a lossy link, counted by the link), and only its length is judged. The summary
  gives the periods, the late ones, and the longest gap beside the autopilot's own setpoint timeout
  (GUID_TIMEOUT, COM_OF_LOSS_T).
* **Judged near an obstacle, on the filter's own premise.** The safety filter lets the vehicle close on a
  margin only as fast as it could still stop after reacting for its ``react_s`` (``obstacles.py``, point 3).
  Within an obstacle's reach (another vehicle's too), a gap between two setpoints as long as that is a
  reaction the filter did not plan for: the setpoint before it could not have been the one that stops the
  vehicle in time. A loaded machine beside a SITL run faster than real time makes such gaps (0.29 wall s
  at speed-up 3 is 0.88 vehicle s) where a real vehicle would have had 0.29 s.
* **Judged, answer by answer.** A setpoint that went out more than one control period of vehicle time
  (the wall's time times the speed-up) after the position it answers arrived is a slow answer: the vehicle
  flew that long on an older setpoint than the one the law had for it, though every position was answered
  and none dropped. A loaded machine makes them in stretches, so their share is judged over every
  SLOW_WINDOW_S of vehicle time, not over the whole flight. (In lockstep the vehicle waits for every answer:
  none is slow.)

A flight whose schedule slipped (more than ``max_late`` of its periods late, one gap as long as
``max_gap_s``, one near an obstacle as long as the filter's reaction time, or more than ``max_slow`` of the
answers of some SLOW_WINDOW_S slow) is not a measurement: it
ends "schedule slipped" (exit 14), never "mission complete".
* **A stall ends in a brake.** A setpoint computed more than STALL_S of vehicle time (the wall clock
  times the speed-up) after the one before follows a stall: it and the rest of the backlog read at once
  with it, and BRAKE_S after them, are stops on the measured velocity (the output stage's hold), so the
  vehicle never resumes a stale plan; the speed limit's ramp starts again from how it flies then.

Pure: times in (and the control thread's CPU clock, which a test gives), verdicts out.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable

STALL_S = 0.5  # vehicle seconds between two computed setpoints that make a stall of our own loop
BRAKE_S = 0.1  # vehicle seconds of stops after a stall's backlog
BACKLOG_WALL_S = 0.02  # wall seconds after a stall's first message in which the rest of its backlog is read
LATE_FACTOR = 1.5  # a gap longer than this many periods makes a late period
SLOW_WINDOW_S = 5.0  # vehicle seconds over which the share of slow answers is judged


class Schedule:
    """One flight's schedule, from tracking on: ``period_s`` the control period, ``speedup`` the vehicle's
    time over wall time."""

    def __init__(self, period_s: float, speedup: float, max_late: float, max_gap_s: float | None,
                 cpu_s: Callable[[], float] = time.thread_time, max_slow: float = 0.15) -> None:
        self.period_s, self.speedup, self.cpu_s = period_s, speedup, cpu_s
        self.max_late, self.max_gap_s, self.max_slow = max_late, max_gap_s, max_slow
        self.periods = 0  # gaps between setpoints sent
        self.late = 0
        self.longest_gap_s = 0.0
        self.near_gap = (0.0, math.inf)  # (gap s, its bound s) of the gap within an obstacle's reach nearest its bound
        self.stalls = 0
        self.longest_stall_s = 0.0
        # of the longest stall's wall time, the CPU time the control loop's thread had (near none: the machine's
        # other work held it off the CPU, or it was blocked; near all of it: its own work)
        self.longest_stall_cpu_s: float | None = None
        self.brakes = 0
        self.answers = 0  # setpoints sent whose answer time is known
        self.slow = 0
        self.slowest_answer_s = 0.0  # vehicle seconds
        self.worst_slow = (0, 0)  # (slow answers, answers) of the SLOW_WINDOW_S with the largest share of them
        self._window: deque[tuple[int, bool]] = deque()  # (vehicle ms, slow) of the last SLOW_WINDOW_S
        self._window_slow = 0
        self._last_sent_ms: int | None = None
        self._last_computed: tuple[int, float, float] | None = None  # (vehicle ms, wall s, thread CPU s)
        self._stall_wall_s = -math.inf
        self._brake_until_ms = -math.inf

    # --- what went out -------------------------------------------------------------------
    def sent(self, t_ms: int, dropped: int = 0, near_bound_s: float | None = None) -> None:
        """A setpoint computed at vehicle time ``t_ms`` went out, ``dropped`` setpoints computed since the last
        one not; ``near_bound_s``: the vehicle is within an obstacle's reach, and this is the safety filter's
        reaction time (None: no obstacle near)."""
        last, self._last_sent_ms = self._last_sent_ms, t_ms
        if last is None or t_ms <= last:
            return
        gap_s = (t_ms - last) / 1000.0
        self.periods += 1
        self.late += gap_s > LATE_FACTOR * self.period_s and dropped > 0
        self.longest_gap_s = max(self.longest_gap_s, gap_s)
        if near_bound_s is not None and gap_s / near_bound_s > self.near_gap[0] / self.near_gap[1]:
            self.near_gap = (gap_s, near_bound_s)

    def answered(self, t_ms: int, answer_wall_s: float) -> None:
        """The setpoint of vehicle time ``t_ms`` went out ``answer_wall_s`` of wall time after the position that
        made it arrived."""
        answer_s = answer_wall_s * self.speedup
        slow = answer_s > self.period_s
        self.answers += 1
        self.slow += slow
        self.slowest_answer_s = max(self.slowest_answer_s, answer_s)
        window = self._window
        window.append((t_ms, slow))
        self._window_slow += slow
        while window[0][0] <= t_ms - 1000.0 * SLOW_WINDOW_S:
            self._window_slow -= window.popleft()[1]
        # judged on half a window's periods at least: a flight's first seconds too, never a sparse stretch's two
        # answers (a landing's: one slow of two was 50 %)
        full = len(window) >= 0.5 * SLOW_WINDOW_S / self.period_s
        if full and (not self.worst_slow[1] or self._window_slow / len(window) > self.worst_slow_fraction):
            self.worst_slow = (self._window_slow, len(window))

    @property
    def worst_slow_fraction(self) -> float:
        slow, answers = self.worst_slow
        return slow / answers if answers else 0.0

    def restart(self) -> None:
        """The gap before the next setpoint is no one's (tracking begins after the take-off's holds)."""
        self._last_sent_ms = None

    # --- stalls --------------------------------------------------------------------------
    def braking(self, t_ms: int, now: float) -> bool:
        """Must the setpoint of vehicle time ``t_ms``, computed at wall time ``now``, be a stop?"""
        last, self._last_computed = self._last_computed, (t_ms, now, self.cpu_s())
        if last is not None:
            stalled_s = (now - last[1]) * self.speedup
            if stalled_s > STALL_S:
                self.stalls += 1
                if stalled_s > self.longest_stall_s:
                    self.longest_stall_s = stalled_s
                    self.longest_stall_cpu_s = self._last_computed[2] - last[2]
                self._stall_wall_s = now
        if now - self._stall_wall_s <= BACKLOG_WALL_S:
            self._brake_until_ms = t_ms + 1000.0 * BRAKE_S
        if t_ms <= self._brake_until_ms:
            self.brakes += 1
            return True
        return False

    # --- the verdict ---------------------------------------------------------------------
    @property
    def late_fraction(self) -> float:
        return self.late / self.periods if self.periods else 0.0

    def slipped(self, autopilot_timeout_s: float | None = None) -> str | None:
        """Why this flight's schedule is not a measurement's, or None (the longest gap's bound: ``max_gap_s``,
        or else the autopilot's own setpoint timeout)."""
        bound = self.max_gap_s if self.max_gap_s is not None else autopilot_timeout_s
        if bound is not None and self.longest_gap_s >= bound:
            whose = "" if self.max_gap_s is not None else ", the autopilot's setpoint timeout"
            return (f"schedule slipped: the vehicle flew {self.longest_gap_s:.2f} s on one setpoint (bound "
                    f"{bound:g} s{whose}){self.stall_cause()}")
        near_s, near_bound_s = self.near_gap
        if near_s >= near_bound_s:
            return (f"schedule slipped: within an obstacle's reach the vehicle flew {near_s:.2f} s on one setpoint "
                    f"(bound {near_bound_s:g} s, the safety filter's reaction time){self.stall_cause()}")
        if self.late_fraction > self.max_late:
            return (f"schedule slipped: {self.late} of {self.periods} control periods late "
                    f"({100 * self.late_fraction:.0f} %, bound {100 * self.max_late:g} %)")
        if self.worst_slow_fraction > self.max_slow:
            slow, answers = self.worst_slow
            return (f"schedule slipped: in its worst {SLOW_WINDOW_S:g} s, {slow} of {answers} setpoints went out "
                    f"more than one control period ({1000 * self.period_s:.0f} ms of vehicle time) after the "
                    f"position they answer ({100 * self.worst_slow_fraction:.0f} %, bound {100 * self.max_slow:g} %)"
                    f"; the slowest {self.slowest_answer_s:.2f} s")
        return None

    def stall_cause(self) -> str:
        """Whose the longest stall was, from the control loop's CPU time in it ("" without a stall)."""
        if self.longest_stall_cpu_s is None:
            return ""
        wall_s = self.longest_stall_s / self.speedup
        ran = self.longest_stall_cpu_s
        whose = ("held off the CPU by the machine's other work, or blocked" if ran < 0.25 * wall_s
                 else "busy with its own work")
        return f"; in its longest stall, {wall_s:.2f} s of wall time, apf-gcs's loop ran {ran:.2f} s: {whose}"

    def summary(self, autopilot_timeout_s: float | None) -> dict:
        max_gap_s = self.max_gap_s if self.max_gap_s is not None else autopilot_timeout_s
        return {"periods": self.periods, "late_periods": self.late, "late_fraction": round(self.late_fraction, 4),
                "longest_gap_s": round(self.longest_gap_s, 3),
                "longest_gap_near_obstacle_s": round(self.near_gap[0], 3),
                "near_obstacle_bound_s": self.near_gap[1] if math.isfinite(self.near_gap[1]) else None,
                "answers": self.answers, "slow_answers": self.slow,
                "worst_slow_fraction": round(self.worst_slow_fraction, 4), "max_slow": self.max_slow,
                "slow_window_s": SLOW_WINDOW_S, "slowest_answer_s": round(self.slowest_answer_s, 3),
                "autopilot_timeout_s": autopilot_timeout_s, "max_gap_s": max_gap_s, "max_late": self.max_late,
                "stalls": self.stalls,
                "longest_stall_s": round(self.longest_stall_s, 3), "stall_brakes": self.brakes,
                "longest_stall_cpu_s": None if self.longest_stall_cpu_s is None else round(self.longest_stall_cpu_s, 3),
                # whatever ended the flight (a lost target's exit 6 too): its figures are no measurement's
                "slipped": self.slipped(autopilot_timeout_s)}
