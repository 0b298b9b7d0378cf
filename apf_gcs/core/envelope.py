"""The safety envelope's rules, as pure verdicts on what the vehicle shows: the
vehicle's own fence, the divergence watchdog and the battery. The flight
(``flight/guard.py``) feeds them and ends the track when one fires; the offline
loop can feed them the same way. ENU metres, m/s and seconds (vehicle time).

The vehicle fence is the target's fence (``fence.Fence``: a cylinder about home
with a floor and a ceiling), now held against the vehicle too:

* **a breach**: the vehicle outside the cylinder by more than ``margin_m``;
* **a predicted breach**: its stopping point outside by more than ``margin_m``,
  the stopping point being the position plus the outward speed times the
  reaction time plus the braking distance, v_out t_react + v_out^2 / (2 a_brake)
  (for the ceiling, the climb rate; for the floor, the descent rate).

The target's fence already slows the vehicle at the wall (V_C toward it is at
most 0.8/s times the room left), so a vehicle that follows its setpoints never
breaches: the vehicle fence fires only when the vehicle does not do what the
law asks, or cannot (wind it cannot beat, a stuck output, a bad estimate).

The divergence watchdog ends a track whose error keeps growing beyond what the
law and the target's speed can explain, by two rules:

* **far and not closing**: the error above ``max_error_m`` for ``max_error_s``
  while it does not shrink faster than ``closing_m_s`` (a catch-up from afar is
  not a divergence: its error shrinks);
* **falling back**: the error above ``min_error_m`` and growing faster than
  ``growth_m_s`` for ``growth_s`` while the law is saturated (it asks for all it
  may, and the gap still grows: wind it cannot beat, a target faster than it).

The error's rate is a first-order low-pass (``rate_tau_s``) of its differences;
a gap in the samples (a lost target) starts both rules again. How long a rule
has held counts the time each sample is credited with: its interval, or less
when the caller says the vehicle was not flying these setpoints then (a backlog
read at once after a stall of the controller credits nothing).

The battery: below ``land_pct`` of its capacity the vehicle lands; below
``warn_pct`` a warning, once. A report of -1 (unknown) is ignored.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .argtypes import require_non_negative
from .fence import BRAKE_M_S2, REACT_S, Fence, stopping_m
from .frames import Vec3


@dataclass(frozen=True, slots=True)
class Breach:
    """A fence breach, actual or predicted."""

    where: str  # "radius", "ceiling" or "floor"
    predicted: bool
    out_m: float  # how far outside (the stopping point's, when predicted), beyond the fence itself
    text: str


@dataclass(frozen=True, slots=True)
class VehicleFence:
    """The fence held against the vehicle's position and velocity (module docstring)."""

    fence: Fence
    margin_m: float = 1.0
    react_s: float = REACT_S
    brake_m_s2: float = BRAKE_M_S2

    def __post_init__(self) -> None:
        require_non_negative(self, ("margin_m", "react_s", "brake_m_s2"))
        if self.brake_m_s2 <= 0:
            raise ValueError(f"brake_m_s2 must be > 0, got {self.brake_m_s2!r}")

    def stopping_m(self, outward_m_s: float) -> float:
        """How far a vehicle moving outward at this speed goes before it stops."""
        return stopping_m(outward_m_s, self.react_s, self.brake_m_s2)

    def check(self, p: Vec3, v: Vec3) -> Breach | None:
        f = self.fence
        de, dn = p[0] - f.center_e_m, p[1] - f.center_n_m
        r = math.hypot(de, dn)
        out = (v[0] * de + v[1] * dn) / r if r > 1e-9 else 0.0
        checks = (("radius", r - f.radius_m, out, f"{r:.1f} m from home, the fence is {f.radius_m:g} m"),
                  ("ceiling", p[2] - f.alt_max_m, v[2], f"{p[2]:.1f} m up, the ceiling is {f.alt_max_m:g} m"),
                  ("floor", f.alt_min_m - p[2], -v[2], f"{p[2]:.1f} m up, the floor is {f.alt_min_m:g} m"))
        for where, beyond_m, _, said in checks:
            if beyond_m > self.margin_m:
                return Breach(where, False, beyond_m, f"fence breached: {said}")
        for where, beyond_m, toward_m_s, said in checks:
            ahead = beyond_m + self.stopping_m(toward_m_s)
            if where != "floor" and ahead > self.margin_m:  # the floor is the ground's: a landing is no breach
                return Breach(where, True, ahead, f"fence breach predicted: {said}, and {toward_m_s:.1f} m/s "
                                                  f"outward would stop {ahead:.1f} m beyond it")
        return None


@dataclass(frozen=True, slots=True)
class WatchdogParams:
    """The divergence watchdog's thresholds (module docstring); errors in m, rates in m/s, times in s."""

    max_error_m: float = 5.0
    max_error_s: float = 5.0
    closing_m_s: float = 0.2
    min_error_m: float = 2.0
    growth_m_s: float = 0.3
    growth_s: float = 3.0
    rate_tau_s: float = 1.0
    gap_s: float = 1.0

    def __post_init__(self) -> None:
        require_non_negative(self, ("max_error_m", "max_error_s", "closing_m_s", "min_error_m", "growth_m_s",
                                    "growth_s", "rate_tau_s", "gap_s"))


@dataclass(frozen=True, slots=True)
class Divergence:
    rule: str  # "far" or "falling back"
    error_m: float
    rate_m_s: float  # the error's rate, > 0 growing
    text: str


class DivergenceWatchdog:
    """Watches the tracking error of one flight; ``update`` says when it diverges."""

    def __init__(self, params: WatchdogParams = WatchdogParams()) -> None:
        self.p = params
        self._last: tuple[float, float] | None = None  # (t_s, error_m)
        self.rate_m_s = 0.0
        self._far_s = 0.0  # how long each rule has held, s
        self._falling_s = 0.0
        self.worst_m = 0.0

    def reset(self) -> None:
        self._last, self.rate_m_s, self._far_s, self._falling_s = None, 0.0, 0.0, 0.0

    def update(self, t_s: float, error_m: float, saturated: bool, credit_s: float | None = None) -> Divergence | None:
        """One sample: the error to the tracked point (m) at vehicle time t_s, whether the law asked for all
        it may (eq. 13's saturation or eqs. 17-18's limit), and how much of the interval since the last sample
        counts toward a rule (None: all of it)."""
        p, last = self.p, self._last
        if not math.isfinite(error_m):
            return None
        if last is not None and not 0.0 < t_s - last[0] <= p.gap_s:
            self.reset()
            last = None
        self._last = (t_s, error_m)
        self.worst_m = max(self.worst_m, error_m)
        if last is None:
            return None
        dt = t_s - last[0]
        credit = dt if credit_s is None else min(dt, max(0.0, credit_s))
        k = dt / (p.rate_tau_s + dt) if p.rate_tau_s > 0 else 1.0
        self.rate_m_s += k * ((error_m - last[1]) / dt - self.rate_m_s)
        far = error_m > p.max_error_m and self.rate_m_s > -p.closing_m_s
        self._far_s = self._far_s + credit if far else 0.0
        falling = saturated and error_m > p.min_error_m and self.rate_m_s > p.growth_m_s
        self._falling_s = self._falling_s + credit if falling else 0.0
        if falling and self._falling_s >= p.growth_s:
            return Divergence("falling back", error_m, self.rate_m_s,
                              f"diverging: {error_m:.1f} m behind and falling back at {self.rate_m_s:.1f} m/s")
        if far and self._far_s >= p.max_error_s:
            return Divergence("far", error_m, self.rate_m_s,
                              f"diverging: {error_m:.1f} m from the target for {self._far_s:.0f} s "
                              f"(the bound is {p.max_error_m:g} m for {p.max_error_s:g} s), not closing")
        return None


@dataclass(frozen=True, slots=True)
class BatteryRule:
    """Land below ``land_pct``, warn below ``warn_pct`` (percent of capacity; 0 turns a rule off)."""

    warn_pct: float = 30.0
    land_pct: float = 15.0

    def __post_init__(self) -> None:
        require_non_negative(self, ("warn_pct", "land_pct"))
        if self.warn_pct > 100 or self.land_pct > 100:
            raise ValueError("battery thresholds are percentages, 0..100")

    def verdict(self, remaining_pct: float) -> str | None:
        """"land", "warn" or None for a reported remaining charge (negative: unknown)."""
        if not math.isfinite(remaining_pct) or remaining_pct < 0:
            return None
        if remaining_pct < self.land_pct:
            return "land"
        if remaining_pct < self.warn_pct:
            return "warn"
        return None
