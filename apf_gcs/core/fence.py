"""A geofence for the tracked point: a vertical cylinder about home.

It acts twice. On the target: one outside is tracked at the nearest point of
the fence, with only the part of its velocity along the wall (counted by the
caller). On V_C (eq. 14), through :meth:`limit`: the vehicle's speed toward
the wall is at most GAIN_PER_S times its distance to it, so it slows as it
nears the wall and never flies through it, and outside it is drawn back in;
and never more than a vehicle could still stop from in the room left, after
REACT_S at that speed and braking at BRAKE_M_S2 (the same stopping distance by
which the vehicle's own fence, ``envelope.VehicleFence``, predicts a breach).
All in the local ENU frame, metres and m/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .frames import Vec3


GAIN_PER_S = 0.8  # the largest speed toward the wall per metre left to it
REACT_S = 0.5  # a vehicle's stopping: this long at its speed (the setpoints' and its own latency), ...
BRAKE_M_S2 = 2.5  # ... then braking at this (ArduCopter's WPNAV_ACCEL default; PX4's MPC_ACC_HOR is 3)


def stopping_m(speed_m_s: float, react_s: float = REACT_S, brake_m_s2: float = BRAKE_M_S2) -> float:
    """How far a vehicle moving at this speed goes before it stops (0 for a speed <= 0)."""
    v = max(0.0, speed_m_s)
    return v * react_s + v * v / (2.0 * brake_m_s2)


def stoppable_m_s(room_m: float, react_s: float = REACT_S, brake_m_s2: float = BRAKE_M_S2) -> float:
    """The largest speed from which a vehicle stops within ``room_m`` (the inverse of :func:`stopping_m`)."""
    if room_m <= 0:
        return 0.0
    return brake_m_s2 * (math.sqrt(react_s * react_s + 2.0 * room_m / brake_m_s2) - react_s)


def toward_wall_limit(room_m: float) -> float:
    """The largest speed toward a wall this far away: the ramp, and what a vehicle could still stop from."""
    return min(GAIN_PER_S * room_m, stoppable_m_s(room_m)) if room_m > 0 else GAIN_PER_S * room_m


@dataclass(frozen=True, slots=True)
class Fence:
    center_e_m: float = 0.0
    center_n_m: float = 0.0
    radius_m: float = 50.0
    alt_min_m: float = 0.2
    alt_max_m: float = 30.0

    def __post_init__(self) -> None:
        if not (self.radius_m > 0 and math.isfinite(self.radius_m)):
            raise ValueError(f"the fence radius must be a finite number > 0 m, got {self.radius_m!r}")
        if not (math.isfinite(self.alt_min_m) and math.isfinite(self.alt_max_m) and self.alt_min_m < self.alt_max_m):
            raise ValueError(f"the fence altitudes must be finite with min < max, got {self.alt_min_m!r} and "
                             f"{self.alt_max_m!r}")

    def at(self, center_e_m: float, center_n_m: float) -> Fence:
        """The same fence about another home."""
        return Fence(center_e_m, center_n_m, self.radius_m, self.alt_min_m, self.alt_max_m)

    def clamp(self, p: Vec3, v: Vec3) -> tuple[Vec3, Vec3, bool]:
        """The target point and velocity, moved inside the fence; True if they had to be."""
        de, dn = p[0] - self.center_e_m, p[1] - self.center_n_m
        r = math.hypot(de, dn)
        e, n, u = p
        ve, vn, vu = v
        moved = False
        if r > self.radius_m:
            k = self.radius_m / r
            e, n = self.center_e_m + de * k, self.center_n_m + dn * k
            ue, un = de / r, dn / r  # outward unit vector
            out = ve * ue + vn * un
            if out > 0:  # keep only the part along the wall
                ve, vn = ve - out * ue, vn - out * un
            moved = True
        if u > self.alt_max_m:
            u, vu, moved = self.alt_max_m, min(vu, 0.0), True
        elif u < self.alt_min_m:
            u, vu, moved = self.alt_min_m, max(vu, 0.0), True
        return (e, n, u), (ve, vn, vu), moved

    def limit(self, p: Vec3, vc: Vec3) -> Vec3:
        """V_C with its speed toward the wall, the ceiling and the floor limited by the room left."""
        ve, vn, vu = vc
        de, dn = p[0] - self.center_e_m, p[1] - self.center_n_m
        r = math.hypot(de, dn)
        if r > 1e-9:
            ue, un = de / r, dn / r
            out = ve * ue + vn * un
            allowed = toward_wall_limit(self.radius_m - r)
            if out > allowed:
                ve, vn = ve - (out - allowed) * ue, vn - (out - allowed) * un
        vu = min(vu, toward_wall_limit(self.alt_max_m - p[2]))
        vu = max(vu, -toward_wall_limit(p[2] - self.alt_min_m))
        return (ve, vn, vu)

