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
  Apart by more than ``agree_m`` for ``agree_s`` (in flight, or by ``BRAKE_AT_ONCE`` times that at all: an
  estimate left behind by a vehicle that flies on) is a disagreement (the flight brakes); for ``recover_s`` more,
  a lasting one (the flight lands: the autopilot is flying on something that is not where the vehicle is).
  The distances are kept for the summary (median, p95, max).
* :class:`FeedDelay`: how late the pose is. An estimator fuses a pose as of its stated delay (ArduPilot's
  VISO_DELAY_MS, PX4's EKF2_EV_DELAY), and between poses it flies on its IMU, so its estimate moves when the
  vehicle moves. A pose that comes later than that shows the same motion later: the lag that lines the pose's
  track up with the estimate's is the feed's delay. It is measured wherever the estimate moves (the take-off's
  climb first, before the vehicle has gone anywhere on the late pose), by least squares over lags of 0 to
  ``DELAY_SEARCH_S``; a lag beyond ``max_delay_s`` that explains the two tracks (``DELAY_FIT``) much better
  than every lag within it, in ``DELAY_CONFIRM`` measurements in a row that agree, is a late feed (an estimate
  that drifts on its own fits no lag, and one lag does not stay). Where the distance rule above needs the vehicle to
  have flown (a feed late by 1 s is only speed x 1 s off), this one needs only a motion the estimate shows.
* :class:`LiftOff`: the take-off's first ``RISE_M``, in the estimate and in the pose. The estimate leaves the
  ground when the vehicle does (on its IMU); the pose, when the feed says so: the gap is the feed's delay, read
  before either track has moved enough for a window. It names the delay where the distance rule lands a
  take-off first (an estimator that takes its height from the late pose, as PX4's may, is held back with it, so
  that the tracks' lag reads less and the climb's none).
"""

from __future__ import annotations

import bisect
import math
from collections import deque

import numpy as np

from .frames import Vec3

JUMP_M = 0.5  # beyond what the velocity explains, in one step
JUMP_ACCEL_M_S2 = 10.0  # what an acceleration may add to that over a longer step: 1/2 a dt^2
BRAKE_AT_ONCE = 1.5  # in flight, apart by this many times agree_m brakes without waiting agree_s
POSE_HISTORY = 400  # poses kept (20 s at 20 Hz)
AGREEMENT_KEPT = 100_000  # distances kept for the summary
DELAY_SEARCH_S = 1.2  # the lags tried, vehicle s
DELAY_STEP_S = 0.02
DELAY_WINDOW_S = 1.5  # of estimates, lined up with the pose at each lag
DELAY_EVERY_S = 0.2  # between measurements
DELAY_MOTION_M = 0.08  # the estimate's own spread (rms about its mean) that a window must show to say anything
DELAY_BETTER = 0.5  # a late lag's misfit must be at most this fraction of the best acceptable lag's
DELAY_FIT = 0.4  # ... and at most this (of the window's spread): the lag explains the two tracks
DELAY_CONFIRM = 3  # late measurements in a row, within DELAY_AGREE_S of each other: a late feed
DELAY_AGREE_S = 0.1
DELAY_MIN_SAMPLES = 8
RISE_M = 0.1  # above its height on the ground: a track has left it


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

    def history(self) -> tuple[deque[float], deque[Vec3]]:
        """The poses kept: their vehicle times, and their ENU positions."""
        return self._times, self._poses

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
        "brake" apart for ``agree_s`` (or, not ``vertical``, by BRAKE_AT_ONCE x ``agree_m``), "land" for
        ``recover_s`` more. ``vertical``: in three dimensions (a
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
        at_once = not vertical and apart >= BRAKE_AT_ONCE * self.agree_m  # growing that fast is no noise
        return "brake" if t_s - since >= self.agree_s or at_once else None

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


def _spread(x: np.ndarray) -> float:
    """The rms distance of 3-D points from their mean."""
    return float(np.sqrt(np.mean(np.sum((x - x.mean(axis=0)) ** 2, axis=1))))


class FeedDelay:
    """How late the pose is against the estimate (module docstring). ``add`` each estimate; ``measure`` with the
    poses forwarded (vehicle times, ENU positions) gives the delay of the newest window, or None."""

    def __init__(self, max_delay_s: float) -> None:
        self.max_delay_s = max_delay_s
        self._times: deque[float] = deque(maxlen=POSE_HISTORY)
        self._estimates: deque[Vec3] = deque(maxlen=POSE_HISTORY)
        self._next_s = -math.inf
        self._late: deque[float | None] = deque(maxlen=DELAY_CONFIRM)  # the newest measurements' late lags
        self._fresh: deque[bool] = deque(maxlen=DELAY_CONFIRM)  # ... and whether each found it fresh
        self.delays_s: deque[float] = deque(maxlen=AGREEMENT_KEPT)  # every measurement, for the summary
        self.late_s: float | None = None  # the delay measured when the feed was found late

    def add(self, t_s: float, estimate: Vec3) -> None:
        if not self._times or t_s > self._times[-1]:
            self._times.append(t_s)
            self._estimates.append(estimate)

    def _misfits(self, pose_t: np.ndarray, pose_p: np.ndarray) -> list[tuple[float, float]]:
        """(lag, misfit) for each lag with a window that moved: the rms of the pose at t + lag less the estimate
        at t, about their mean difference (a constant offset, such as a barometer's height, is no delay), over
        the estimate's own spread. Every lag is tried on the same window of estimates."""
        te, pe = np.asarray(self._times), np.asarray(self._estimates)
        end = min(te[-1], pose_t[-1] - DELAY_SEARCH_S)  # one window for every lag: the newest that each can see
        m = (te <= end) & (te >= end - DELAY_WINDOW_S) & (te >= pose_t[0])
        if m.sum() < DELAY_MIN_SAMPLES:
            return []
        t, e = te[m], pe[m]
        spread = _spread(e)
        if spread < DELAY_MOTION_M:
            return []
        lags = np.arange(0.0, DELAY_SEARCH_S + 1e-9, DELAY_STEP_S)
        at = (t[None, :] + lags[:, None]).ravel()  # every lag's times at once: three interpolations, not 3 a lag
        q = np.stack([np.interp(at, pose_t, pose_p[:, k]) for k in range(3)], axis=-1).reshape(len(lags), len(t), 3)
        d = q - e[None, :, :]
        d -= d.mean(axis=1, keepdims=True)
        misfit = np.sqrt(np.mean(np.sum(d * d, axis=2), axis=1)) / spread
        return [(float(lag), float(m)) for lag, m in zip(lags, misfit, strict=True)]

    def measure(self, pose_t, pose_p) -> float | None:
        """The pose's delay (vehicle s) behind the estimate in the newest window, at most every DELAY_EVERY_S;
        None between measurements, without both poses and estimates, or where the estimate did not move."""
        if len(self._times) < DELAY_MIN_SAMPLES or len(pose_t) < 2 or self._times[-1] < self._next_s:
            return None
        self._next_s = self._times[-1] + DELAY_EVERY_S
        fits = self._misfits(np.asarray(pose_t, dtype=float), np.asarray(pose_p, dtype=float))
        within = [f for lag, f in fits if lag <= self.max_delay_s]
        beyond = [(f, lag) for lag, f in fits if lag > self.max_delay_s]
        if not within:
            return None
        delay = min(fits, key=lambda lf: lf[1])[0]
        self.delays_s.append(delay)
        fit = min(beyond)[0] if beyond else math.inf
        late = fit <= DELAY_FIT and fit <= DELAY_BETTER * min(within)
        self._late.append(delay if late else None)
        self._fresh.append(not late and min(within) <= DELAY_FIT)  # a lag within the bound explains the tracks
        if len(self._late) == DELAY_CONFIRM and None not in self._late and self.late_s is None:
            kept = [d for d in self._late if d is not None]
            if max(kept) - min(kept) <= DELAY_AGREE_S:
                self.late_s = delay
        return delay

    def judged(self) -> bool:
        """Is the feed known fresh (DELAY_CONFIRM measurements in a row that a lag within the bound explains) or
        late? A feed whose windows moved but fit no lag is neither: ``unclear``."""
        return self.late_s is not None or (len(self._fresh) == DELAY_CONFIRM and all(self._fresh))

    @property
    def unclear(self) -> bool:
        """It measured, but neither found the feed fresh nor late (the two tracks line up at no lag)."""
        return bool(self.delays_s) and not self.judged()

    def climb_lag(self, t_s: float, pose_up_m: float) -> float | None:
        """How long before ``t_s`` the estimate was as high as the pose of ``t_s`` (vehicle s): in a climb, the
        pose's lag read at once, before a window has moved enough to measure. None if the estimate was never as
        low as that in the kept history; 0 if it is no higher now."""
        te = np.asarray(self._times)
        ze = np.asarray(self._estimates)[:, 2] if self._estimates else np.zeros(0)
        upto = te <= t_s
        te, ze = te[upto], ze[upto]
        below = np.nonzero(ze <= pose_up_m)[0]
        if not len(below):
            return None
        i = int(below[-1])
        if i == len(ze) - 1:
            return 0.0
        t_at = te[i] + (pose_up_m - ze[i]) / (ze[i + 1] - ze[i]) * (te[i + 1] - te[i])
        return float(t_s - t_at)

    def summary(self) -> dict:
        d = np.asarray(self.delays_s, dtype=float)
        out: dict = {"measured": int(len(d)), "max_delay_s": self.max_delay_s}
        if len(d):
            out |= {"median_s": round(float(np.median(d)), 3), "max_s": round(float(d.max()), 3)}
        if self.late_s is not None:
            out["late_s"] = round(self.late_s, 3)

        return out


class LiftOff:
    """When the estimate and the pose each first rose ``RISE_M`` above their heights on the ground (module
    docstring). ``ground`` while the vehicle is down (each sample); ``climb`` once it is climbing on its take-off,
    with the estimate of vehicle time ``t_s`` and the pose as forwarded at ``pose_t_s``."""

    def __init__(self) -> None:
        self._ground: tuple[float, float] | None = None  # the estimate's and the pose's heights (ENU up, m)
        self.estimate_rose_s: float | None = None
        self.pose_rose_s: float | None = None

    def ground(self, estimate_up_m: float, pose_up_m: float) -> None:
        self._ground, self.estimate_rose_s, self.pose_rose_s = (estimate_up_m, pose_up_m), None, None

    def climb(self, t_s: float, estimate_up_m: float, pose_t_s: float, pose_up_m: float) -> None:
        if self._ground is None:
            return
        if self.estimate_rose_s is None and estimate_up_m > self._ground[0] + RISE_M:
            self.estimate_rose_s = t_s
        if self.pose_rose_s is None and pose_up_m > self._ground[1] + RISE_M:
            self.pose_rose_s = pose_t_s

    def lag_s(self, t_s: float) -> tuple[float, bool] | None:
        """The pose's rise behind the estimate's (s), and whether that is only the least it can be (the pose has
        not risen by ``t_s``); None where the estimate has not risen, or the pose rose first."""
        if self.estimate_rose_s is None:
            return None
        if self.pose_rose_s is None:
            return t_s - self.estimate_rose_s, True
        lag = self.pose_rose_s - self.estimate_rose_s
        return (lag, False) if lag >= 0.0 else None
