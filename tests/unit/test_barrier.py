"""A formation's simulators in lockstep step together (flight/barrier.py): a step is answered once every
simulator still flying has handed over one at least as late; a silent one is left out."""

import math

from apf_gcs.flight import barrier as B


class Member:
    def __init__(self) -> None:
        self.handed: list[float] = []  # steps handed over, not yet answered
        self.answered: list[float] = []
        self.vehicle_clock_s: float | None = None
        self.last_handover_wall_s = 100.0  # (a session starts its watch when it is made)
        self.flying = True

    def hand(self, t_s: float, wall_s: float) -> None:
        self.handed.append(t_s)
        self.vehicle_clock_s, self.last_handover_wall_s = t_s, wall_s

    def answer_through(self, t_s: float) -> None:
        self.answered += [t for t in self.handed if t <= t_s]
        self.handed = [t for t in self.handed if t > t_s]


def test_that_a_step_waits_for_the_slowest_and_a_silent_simulator_is_left_out(monkeypatch):
    wall = [100.0]
    monkeypatch.setattr(B.time, "monotonic", lambda: wall[0])
    a, b, c = Member(), Member(), Member()
    bar = B.StepBarrier()
    for m in (a, b, c):
        bar.join(m)
    a.hand(0.01, 100.0)
    b.hand(0.01, 100.0)
    bar.release()
    assert a.answered == b.answered == [] and bar.clock_s == 0.0  # c has handed nothing yet: it boots
    c.hand(0.01, 100.0)
    bar.release()
    assert a.answered == b.answered == c.answered == [0.01] and bar.clock_s == 0.01
    a.hand(0.02, 100.1)
    b.hand(0.02, 100.1)
    bar.release()
    assert a.answered == [0.01] and bar.clock_s == 0.01  # c is behind: a and b wait for it
    wall[0] = 100.0 + B.STRAGGLER_WALL_S + 0.01  # c's simulator has handed nothing for a wall second
    bar.release()
    assert a.answered == b.answered == [0.01, 0.02] and bar.clock_s == 0.02 and bar.stragglers == 1
    a.hand(0.03, wall[0])
    b.flying = False  # b's flight ended: its steps go at once, and nobody waits for it
    b.hand(0.05, wall[0])
    bar.release()
    assert a.answered[-1] == 0.03 and b.answered[-1] == 0.05 and bar.clock_s == 0.03
    assert math.isfinite(bar.clock_s)
