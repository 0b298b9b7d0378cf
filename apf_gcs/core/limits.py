"""The speed and acceleration limit on every velocity a flight commands.

Beyond the paper: eq. 13 saturates the gradient's pull V, but V_C = V_T + V
(eq. 14) has no bound of its own. A target's velocity feed-forward, a slot in
a turning heading frame, or the obstacles' field can each ask for any speed,
and step to it at once. This limit is the last word on the velocity that goes
out, whatever produced it:

* the horizontal speed at most ``horizontal_m_s`` (the direction kept: a
  scaled-down command still points where the law and the safety filter want);
* the vertical speed within ``up_m_s`` and ``down_m_s``;
* the feed-forward (eq. 14's V_T: the target's velocity, or a formation
  slot's, which a turning heading frame swings) changing by at most
  ``accel_m_s2`` per second horizontally, so that a mission which starts
  moving, a corner of V_T, or a slot's frame that turns ramps the command
  instead of stepping it. The gradient's pull V is not ramped: it closes the
  loop on the position, and slowing it is lag (a ramp on the whole V_C flew the
  rectangle at 0.277 m RMS against 0.195). The ramp starts from the vehicle's
  measured velocity when tracking begins, after a stop and after a stall of the
  control loop (:meth:`CommandLimiter.reset`), never from a stale command.

The vertical axis is only capped: an altitude step is already spread by the
laws (eq. 19's gain, the preview law's climb window), and the fly-aways this
guards against are horizontal.

Pure: velocities in ENU m/s, times in vehicle seconds, no clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .frames import Vec3

MAX_RAMP_DT_S = 1.0  # a longer step between two commands is a new start: nothing to ramp from


@dataclass(frozen=True, slots=True)
class SpeedLimits:
    """horizontal_m_s: the largest horizontal speed commanded, m/s.
    up_m_s, down_m_s: the largest climb and descent rates commanded, m/s.
    accel_m_s2: the largest rate of change of the horizontal command, m/s^2 (``math.inf``: no ramp)."""

    horizontal_m_s: float = math.inf
    up_m_s: float = math.inf
    down_m_s: float = math.inf
    accel_m_s2: float = math.inf

    def __post_init__(self) -> None:
        for name in self.__slots__:
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or math.isnan(value) or value <= 0:
                raise ValueError(f"{name} must be a number > 0, got {value!r}")

    def describe(self) -> str:
        """The limits in one phrase, for the envelope's line."""
        def show(x: float, unit: str) -> str:
            return "none" if math.isinf(x) else f"{x:g} {unit}"
        return (f"speed {show(self.horizontal_m_s, 'm/s')} horizontally, {show(self.up_m_s, 'm/s')} up, "
                f"{show(self.down_m_s, 'm/s')} down, accel {show(self.accel_m_s2, 'm/s^2')}")


def capped(v_enu_m_s: Vec3, limits: SpeedLimits) -> tuple[Vec3, bool]:
    """The velocity within the speed limits (horizontal direction kept); whether it was changed."""
    e, n, u = v_enu_m_s
    h = math.hypot(e, n)
    changed = False
    if h > limits.horizontal_m_s:
        k = limits.horizontal_m_s / h
        e, n, changed = e * k, n * k, True
    if u > limits.up_m_s:
        u, changed = limits.up_m_s, True
    elif u < -limits.down_m_s:
        u, changed = -limits.down_m_s, True
    return (e, n, u), changed


class CommandLimiter:
    """The limit of one flight's commands: the feed-forward's ramp (with the last one's memory) and the speed
    cap on what goes out, with counters of how often each bit (``summary``)."""

    def __init__(self, limits: SpeedLimits) -> None:
        self.limits = limits
        self._last: tuple[float, float, float] | None = None  # (t s, east m/s, north m/s) of the last feed-forward
        self.commands = 0
        self.speed_limited = 0
        self.accel_limited = 0

    def reset(self, t_s: float, measured_enu_m_s: Vec3 | None) -> None:
        """The ramp starts again from the measured velocity (tracking begins; a stop; a stall of the loop)."""
        self._last = (t_s, measured_enu_m_s[0], measured_enu_m_s[1]) if measured_enu_m_s is not None else None

    def feed_forward(self, t_s: float, v_enu_m_s: Vec3) -> Vec3:
        """The target's (or a slot's) velocity as it is fed forward at ``t_s`` (eq. 14's V_T): its horizontal
        part changing by at most ``accel_m_s2`` a second. The gradient's pull V, which closes the loop on the
        position, is added to it whole: only what the target does is ramped, never the correction."""
        e, n, u = v_enu_m_s
        last, a_max = self._last, self.limits.accel_m_s2
        if last is not None and math.isfinite(a_max):
            dt = t_s - last[0]
            if 0.0 <= dt <= MAX_RAMP_DT_S:
                de, dn = e - last[1], n - last[2]
                step, allowed = math.hypot(de, dn), a_max * dt
                if step > allowed:
                    k = allowed / step
                    e, n = last[1] + de * k, last[2] + dn * k
                    self.accel_limited += 1
        self._last = (t_s, e, n)
        return (e, n, u)

    def cap(self, v: Vec3) -> Vec3:
        """The speed limits on a command that goes out, counted. The horizontal norm and the vertical part are
        the same in any frame that shares the vertical axis (ENU, or a body frame's FLU speeds)."""
        out, limited = capped(v, self.limits)
        self.commands += 1
        self.speed_limited += limited
        return out

    def summary(self) -> dict:
        lim = self.limits

        def finite(x: float) -> float | None:
            return x if math.isfinite(x) else None
        return {"max_speed_m_s": finite(lim.horizontal_m_s), "max_up_m_s": finite(lim.up_m_s),
                "max_down_m_s": finite(lim.down_m_s), "max_accel_m_s2": finite(lim.accel_m_s2),
                "commands": self.commands, "speed_limited": self.speed_limited,
                "accel_limited": self.accel_limited}
