"""Watching the autopilot's position estimate: steps it cannot have flown, and (flying on an external pose)
an estimate that no longer agrees with the pose it is given.

Two rules, both pure (times in vehicle seconds, positions ENU metres):

* :class:`JumpDetector`: a LOCAL_POSITION_NED more than ``JUMP_M`` (plus what an acceleration of
  ``JUMP_ACCEL_M_S2`` explains) beyond where the last one and its velocity put it is a step of the estimate
  (an EKF reset, a lane switch, a GPS glitch). One sample off is an outlier and is dropped; two in a row that
  agree with each other are a jump, and its offset is returned. It watches the estimate as it comes (the
  raw one): the flight takes the jumps' sum out of every position after it, so that the target, the mission
  and the fence keep where they were relative to the vehicle (it is re-referenced), and brakes.
* :class:`PoseAgreement`: with ``--vehicle-pose`` apf-gcs holds both the pose it forwarded and the estimate
  that came back. The estimate lags the pose by the estimator's delay, so each estimate is compared with the
  pose interpolated at the estimate's own vehicle time (the poses are kept by the vehicle time at which they
  were forwarded). Horizontally, but in the take-off's climb in three dimensions (ArduPilot's documented
  set-up takes the height from its barometer, which may drift from the pose's over a flight).
  Apart by more than ``agree_m`` for ``agree_s`` is a disagreement (the flight brakes); for ``recover_s`` more,
  a lasting one (the flight lands: the autopilot is flying on something that is not where the vehicle is).
  The distances are kept for the summary (median, p95, max).
"""

from __future__ import annotations

import bisect
import math
from collections import deque

import numpy as np

from .frames import Vec3

JUMP_M = 0.5  # beyond what the velocity explains, in one step
JUMP_ACCEL_M_S2 = 10.0  # what an acceleration may add to that over a longer step: 1/2 a dt^2
POSE_HISTORY = 400  # poses kept (20 s at 20 Hz)
AGREEMENT_KEPT = 100_000  # distances kept for the summary


class JumpDetector:
    """Steps of the estimate that its own velocity cannot explain (module docstring)."""

    def __init__(self, jump_m: float = JUMP_M) -> None:
        self.jump_m = jump_m
        self._last: tuple[float, Vec3, Vec3] | None = None  # (t, position, velocity) of the last accepted
        self._candidate: tuple[float, Vec3, Vec3] | None = None  # a sample off the track, not yet confirmed

    def _off(self, ref: tuple[float, Vec3, Vec3], t_s: float, p: Vec3) -> Vec3:
        t0, p0, v0 = ref
        dt = t_s - t0
        return (p[0] - p0[0] - v0[0] * dt, p[1] - p0[1] - v0[1] * dt, p[2] - p0[2] - v0[2] * dt)

    def _bound(self, dt: float) -> float:
        return self.jump_m + 0.5 * JUMP_ACCEL_M_S2 * dt * dt

    def add(self, t_s: float, p: Vec3, v: Vec3) -> tuple[bool, Vec3 | None]:
        """A new estimate: (accept it?, the jump's offset if it confirms one). A sample not accepted is the
        first off the track: dropped unless the next one agrees with it."""
        last = self._last
        if last is None or t_s <= last[0]:
            self._last = (t_s, p, v)
            return True, None
        off = self._off(last, t_s, p)
        if math.sqrt(off[0] ** 2 + off[1] ** 2 + off[2] ** 2) <= self._bound(t_s - last[0]):
            self._last, self._candidate = (t_s, p, v), None
            return True, None
        cand = self._candidate
        if cand is not None and t_s > cand[0]:
            c_off = self._off(cand, t_s, p)
            if math.sqrt(c_off[0] ** 2 + c_off[1] ** 2 + c_off[2] ** 2) <= self._bound(t_s - cand[0]):
                jump = self._off(last, cand[0], cand[1])  # where the first sample off the track was put
                self._last, self._candidate = (t_s, p, v), None
                return True, jump
        self._candidate = (t_s, p, v)
        return False, None


class PoseAgreement:
    """The estimate against the pose forwarded at the same vehicle time (module docstring)."""

    def __init__(self, agree_m: float, agree_s: float, recover_s: float) -> None:
        self.agree_m, self.agree_s, self.recover_s = agree_m, agree_s, recover_s
        self._times: deque[float] = deque(maxlen=POSE_HISTORY)
        self._poses: deque[Vec3] = deque(maxlen=POSE_HISTORY)
        self._apart_since: float | None = None  # vehicle time the present disagreement began
        self._agree_since: float | None = None  # ... and the present agreement
        self.apart_m: deque[float] = deque(maxlen=AGREEMENT_KEPT)
        self.last: tuple[float, Vec3, Vec3] | None = None  # (apart m, pose, estimate) of the newest comparison

    def sent(self, t_s: float, p: Vec3) -> None:
        """A pose went out at vehicle time ``t_s``."""
        if self._times and t_s <= self._times[-1]:
            return  # (the vehicle's clock, extrapolated, did not move on: keep the first)
        self._times.append(t_s)
        self._poses.append(p)

    def pose_at(self, t_s: float) -> Vec3 | None:
        """The pose at vehicle time ``t_s``, interpolated between the two forwarded about it; None outside the
        kept history (before the first, or more than a second after the newest)."""
        times = self._times
        if not times or t_s < times[0] or t_s > times[-1] + 1.0:
            return None
        i = bisect.bisect_right(times, t_s)
        if i >= len(times):
            return self._poses[-1]
        t0, t1 = times[i - 1], times[i]
        k = (t_s - t0) / (t1 - t0)
        a, b = self._poses[i - 1], self._poses[i]
        return (a[0] + k * (b[0] - a[0]), a[1] + k * (b[1] - a[1]), a[2] + k * (b[2] - a[2]))

    def compare(self, t_s: float, estimate: Vec3, vertical: bool = False) -> str | None:
        """The estimate of vehicle time ``t_s``: None while they agree (or there is no pose to compare with),
        "brake" apart for ``agree_s``, "land" for ``recover_s`` more. ``vertical``: in three dimensions (a
        take-off's climb, where a late pose lags the estimate by the climb rate times its delay)."""
        pose = self.pose_at(t_s)
        if pose is None:
            return None
        dz = estimate[2] - pose[2] if vertical else 0.0
        apart = math.sqrt((estimate[0] - pose[0]) ** 2 + (estimate[1] - pose[1]) ** 2 + dz * dz)
        self.apart_m.append(apart)
        self.last = (apart, pose, estimate)
        if apart <= self.agree_m:
            self._apart_since = None
            self._agree_since = self._agree_since if self._agree_since is not None else t_s
            return None
        self._agree_since = None
        since = self._apart_since = self._apart_since if self._apart_since is not None else t_s
        if t_s - since >= self.agree_s + self.recover_s:
            return "land"
        return "brake" if t_s - since >= self.agree_s else None

    def agreed_for(self, t_s: float) -> float:
        """How long (vehicle s) the estimate has agreed with the pose up to ``t_s`` (0 while apart, or before any
        comparison)."""
        return 0.0 if self._agree_since is None else max(0.0, t_s - self._agree_since)

    def summary(self) -> dict:
        d = np.asarray(self.apart_m, dtype=float)
        if not len(d):
            return {"compared": 0}
        return {"compared": int(len(d)), "median_m": round(float(np.median(d)), 4),
                "p95_m": round(float(np.percentile(d, 95)), 4), "max_m": round(float(d.max()), 4),
                "agree_m": self.agree_m, "agree_s": self.agree_s, "recover_s": self.recover_s}
