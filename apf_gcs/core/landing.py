"""The landing on a moving pad, as a pure state machine: what the vehicle shows
and where the pad is, in; the point to track, out.

The law does not change. While landing, it tracks a point above the pad, at a
height that the landing moves: the pad's position plus ``(0, 0, h_ref)``, with
the pad's velocity (its motion fed forward) plus the reference's own climb
rate. So the horizontal tracking of the pad is the same as before the landing,
and the descent is a moving vertical reference. All ENU, metres, m/s, seconds
of vehicle time; h is the vehicle's height above the pad, z - z_pad.

Stages::

    APPROACH --gate held settle_s at the approach height--> DESCEND
    DESCEND  --h < commit_m-->                              COMMITTED
    COMMITTED --touchdown-->                                TOUCHDOWN (then the flight disarms)
    DESCEND  --gate lost for grace_s-->                     CLIMB (an abort) --at the approach height--> APPROACH
    any      --the pad lost-->                              PAD_LOST: climb in place, then FAILED
    an abort with no attempt left, or no gate at the approach height within approach_timeout_s: FAILED

* **The gate** is a cone that narrows with height: the horizontal error to the
  pad's centre at most ``cone_base_m + cone_slope * h`` and the horizontal
  speed relative to the pad at most ``speed_base_m_s + speed_slope_1_s * h``;
  and the pad itself not accelerating harder than ``pad_accel_max_m_s2``
  (estimated from the changes of its velocity), which a vehicle could not
  follow down onto it.
  A descent goes on only inside it, and begins only with the pad's
  acceleration under ``begin_accel_fraction`` of that limit: a pad that
  turns near the limit (a 5 m/s ship on a 20 m radius, 1.25 m/s²) would
  otherwise read over it on its noise low in the descent, and abort there.
* **The descent**: h_ref falls at ``descent_m_s`` (slowing in proportion to the
  height below ``slow_below_m``, to ``final_m_s``), never more than ``lead_m``
  below the vehicle (so the law's vertical pull stays small and the descent
  rate is the reference's); from ``commit_m`` down, the vertical command is the
  pad's own climb rate minus ``final_m_s``, nothing else.
* **Committed** below ``commit_m``: a lost gate no longer aborts (a last
  centimetre of error is not worth a climb), but an error beyond
  ``abort_fraction * pad_radius_m``, or a horizontal speed relative to the pad
  above ``touchdown_speed_m_s`` (0.4 m/s), still does: nobody touches down off the pad
  on purpose, nor skids onto it (a pad that speeds up under the vehicle); a
  touchdown that happens off the pad (or faster than that relative to it) all
  the same is reported as one, never as a landing; so does a committed descent that has not touched down
  10 s after it would have.
* **Touchdown**: the autopilot says it is on the ground, or the vehicle is
  within ``touchdown_m`` of the pad with its vertical speed relative to the pad
  under ``still_m_s`` for ``touchdown_s`` (the descent has stopped; twice
  as long when higher, since the pad's own height may be off by that much).
  Below ``slow_below_m`` a vehicle that has stopped horizontally (under
  ``held_fraction`` of the pad's speed) under a pad that moves on steadily (at
  least ``held_pad_m_s``), and no longer descends, is held by the ground
  too, however its height estimate drifts up: a virtual pad's static ground
  stops the vehicle dead while PX4 SIH's estimate still said 0.45 m and then
  rose at 0.1-0.2 m/s. An
  autopilot's own land detector may never fire on a moving deck (ArduCopter
  SITL's did not); this one does not need it.
* **On the deck** (a touchdown being confirmed, and after it) the point
  tracked horizontally is the vehicle's own, with the pad's velocity: nothing
  pulls it across the deck (a vehicle that tilts to chase the centre while it
  rests on the deck skids over it; on ArduCopter SITL's accelerating ship it
  skidded off).
* **An abort** climbs back to the approach height and tries again, up to
  ``attempts`` descents in all. A pad that stops reporting is no pad to land
  on: the vehicle climbs in place to the approach height above where the pad
  was, and the landing fails (the flight then holds). For a landing the pad
  is lost once its newest measurement is ``pad_max_age_s`` old, long before
  the track's own target timeout: nobody lands on where a pad was.

Below the fence's floor (apf-gcs's own, 0.2 m by default) only while
``floor_open``: descending or committed, so inside the gate, over the pad.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass, field, fields

from .argtypes import require_non_negative
from .frames import Vec3


ACCEL_SPAN_S = 0.4  # the pad's acceleration: its velocity's change over this long


class Stage(enum.Enum):
    APPROACH = "approach"
    DESCEND = "descend"
    COMMITTED = "committed"
    CLIMB = "climb"
    PAD_LOST = "pad lost"
    TOUCHDOWN = "touchdown"
    FAILED = "failed"


@dataclass(frozen=True, slots=True)
class LandingParams:
    """The landing's heights, speeds and gate (the module docstring)."""

    approach_m: float = 1.5  # the height above the pad of the approach and of every retry
    pad_radius_m: float = 0.5  # the pad (a deck): a committed descent aborts beyond abort_fraction of it
    attempts: int = 3  # descents in all, the first included
    descent_m_s: float = 0.5
    final_m_s: float = 0.3  # the descent rate below commit_m, whatever the error
    commit_m: float = 0.3
    slow_below_m: float = 1.0
    lead_m: float = 0.1
    cone_base_m: float = 0.15
    cone_slope: float = 0.3  # metres of error allowed per metre of height
    speed_base_m_s: float = 0.3
    speed_slope_1_s: float = 0.4
    settle_s: float = 1.0  # the gate held this long at the approach height before each descent
    grace_s: float = 0.4  # a gate lost this long is an abort (one outlier is not)
    abort_fraction: float = 0.75
    touchdown_speed_m_s: float = 0.4  # a committed descent faster than this relative to the pad aborts
    pad_accel_max_m_s2: float = 1.5  # a pad that accelerates harder is no pad to land on now (the gate)
    begin_accel_fraction: float = 0.7  # a descent begins only with the pad's acceleration under this part of it
    touchdown_m: float = 0.12
    still_m_s: float = 0.15
    touchdown_s: float = 0.2
    held_pad_m_s: float = 0.5  # a pad at least this fast that the vehicle has stopped under ...
    held_fraction: float = 0.25  # ... (its own horizontal speed below this part of the pad's) holds it: contact
    climb_m_s: float = 0.8
    approach_timeout_s: float = 30.0  # at the approach height without the gate: the landing fails
    pad_max_age_s: float = 0.6  # a pad measured longer ago than this is no pad to land on (a 5 Hz beacon: 3 of them)
    at_height_m: float = 0.2  # "at the approach height": within this

    def __post_init__(self) -> None:
        require_non_negative(self, tuple(f.name for f in fields(self) if f.name != "attempts"))
        if self.attempts < 1:
            raise ValueError(f"attempts must be at least 1, got {self.attempts!r}")
        for name in ("approach_m", "pad_radius_m", "descent_m_s", "final_m_s", "climb_m_s", "commit_m",
                     "slow_below_m"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if self.begin_accel_fraction > 1.0:
            raise ValueError(f"begin_accel_fraction must be at most 1 (a part of pad_accel_max_m_s2), got "
                             f"{self.begin_accel_fraction!r}")
        if self.commit_m >= self.approach_m:
            raise ValueError(f"the commit height ({self.commit_m:g} m) must be below the approach height "
                             f"({self.approach_m:g} m)")

    def cone_m(self, h_m: float) -> float:
        """The horizontal error allowed at this height."""
        return self.cone_base_m + self.cone_slope * max(0.0, h_m)

    def descent_rate_m_s(self, h_m: float) -> float:
        """The descent's rate at this height: descent_m_s, slowing in proportion to the height below
        slow_below_m, never below final_m_s (a height estimate that is off meets the ground slowly)."""
        return max(self.final_m_s, min(self.descent_m_s, self.descent_m_s * h_m / self.slow_below_m))

    def speed_m_s(self, h_m: float) -> float:
        """The horizontal speed relative to the pad allowed at this height."""
        return self.speed_base_m_s + self.speed_slope_1_s * max(0.0, h_m)


@dataclass(frozen=True, slots=True)
class Guidance:
    """What the law tracks now, and what the landing has come to."""

    stage: Stage
    target_enu_m: Vec3
    target_vel_enu_m_s: Vec3
    floor_open: bool  # the fence's floor may be passed (over the pad, inside the gate)
    track_pad: bool  # the horizontal is the pad's (False: held where the pad was lost)


@dataclass(slots=True)
class Touchdown:
    t_s: float
    error_m: float  # horizontal, to the pad's centre
    relative_speed_m_s: float  # horizontal, to the pad
    vertical_speed_m_s: float  # the vehicle's relative to the pad as it touched (the last before it stopped)
    how: str  # "the autopilot's landed state" or "descent stopped"


@dataclass(slots=True)
class Abort:
    t_s: float
    attempt: int
    height_m: float
    why: str


@dataclass
class Landing:
    """One landing, from the moment the track hands over (``start``) to a touchdown or a failure."""

    params: LandingParams = field(default_factory=LandingParams)
    stage: Stage = Stage.APPROACH
    attempt: int = 0  # descents begun
    aborts: list[Abort] = field(default_factory=list)
    touchdown: Touchdown | None = None
    failure: str | None = None
    h_ref_m: float = math.nan
    _t_s: float | None = None
    _since_s: float | None = None  # when the current condition (gate held, gate lost, still) began
    _stage_t0_s: float = 0.0
    _lost_xy: tuple[float, float] | None = None
    pad_z_m: float = 0.0  # the pad's height, as last seen
    _contact_vz: float = 0.0
    pad_accel_m_s2: float = 0.0  # the pad's horizontal acceleration, as estimated
    _pad_v: deque = field(default_factory=deque)  # (t, vx, vy) of the last ACCEL_SPAN_S
    _was_moving: bool = False  # it has been descending in this descent
    _stopped_since_s: float | None = None
    _contact: tuple[float, float] | None = None  # (error, relative speed) as the stop began
    _air: tuple[float, float] | None = None  # (error, relative speed) when it was last seen descending
    _prev: tuple[float, float] = (0.0, 0.0)
    _last_err: float = 0.0
    _last_rel: float = 0.0
    disarmed: bool = False  # set by the flight once the vehicle shows itself disarmed

    @property
    def done(self) -> bool:
        return self.stage in (Stage.TOUCHDOWN, Stage.FAILED)

    def _go(self, stage: Stage, t_s: float) -> None:
        self.stage, self._stage_t0_s, self._since_s = stage, t_s, None
        if stage not in (Stage.COMMITTED, Stage.TOUCHDOWN):  # a descent goes on into the committed stage
            self._was_moving, self._stopped_since_s, self._air = False, None, None

    def _held(self, cond: bool, t_s: float, for_s: float) -> bool:
        """Has ``cond`` been true for ``for_s``? (one condition at a time per stage)"""
        if not cond:
            self._since_s = None
            return False
        if self._since_s is None:
            self._since_s = t_s
        return t_s - self._since_s >= for_s

    def _abort(self, t_s: float, h_m: float, why: str) -> None:
        self.aborts.append(Abort(t_s, self.attempt, h_m, why))
        if self.attempt >= self.params.attempts:
            self.failure = f"{why}; no landing attempt left ({self.attempt} of {self.params.attempts})"
            self._go(Stage.FAILED, t_s)
        else:
            self._go(Stage.CLIMB, t_s)

    def step(self, t_s: float, vehicle_enu_m: Vec3, vehicle_vel_enu_m_s: Vec3, pad_enu_m: Vec3 | None,
             pad_vel_enu_m_s: Vec3, landed: bool = False) -> Guidance:
        """One setpoint's worth: the vehicle as it shows itself, the pad (None: it stopped reporting),
        and whether the autopilot says the vehicle is on the ground."""
        p = self.params
        if self._t_s is None:
            self._stage_t0_s = t_s
        dt = 0.0 if self._t_s is None else max(0.0, min(0.5, t_s - self._t_s))
        self._t_s = t_s
        if pad_enu_m is None or self.stage is Stage.PAD_LOST:
            return self._pad_lost(t_s, dt, vehicle_enu_m)
        h = vehicle_enu_m[2] - pad_enu_m[2]
        if math.isnan(self.h_ref_m):
            self.h_ref_m = h
        self._lost_xy, self.pad_z_m = (vehicle_enu_m[0], vehicle_enu_m[1]), pad_enu_m[2]
        err = math.hypot(vehicle_enu_m[0] - pad_enu_m[0], vehicle_enu_m[1] - pad_enu_m[1])
        rel = math.hypot(vehicle_vel_enu_m_s[0] - pad_vel_enu_m_s[0], vehicle_vel_enu_m_s[1] - pad_vel_enu_m_s[1])
        rel_vz = vehicle_vel_enu_m_s[2] - pad_vel_enu_m_s[2]
        accel = self._pad_accel(t_s, pad_vel_enu_m_s)
        begin_accel = p.begin_accel_fraction * p.pad_accel_max_m_s2  # steady enough to begin a descent on
        # the ground holds a vehicle that has stopped horizontally under a pad that moves on steadily (a virtual
        # pad on static ground, where PX4 SIH's height estimate may still put the vehicle half a metre up)
        pad_speed = math.hypot(pad_vel_enu_m_s[0], pad_vel_enu_m_s[1])
        held = (h <= p.slow_below_m and pad_speed >= p.held_pad_m_s and accel <= begin_accel
                and math.hypot(vehicle_vel_enu_m_s[0], vehicle_vel_enu_m_s[1]) <= p.held_fraction * pad_speed)
        in_cone = err <= p.cone_m(h) and rel <= p.speed_m_s(h)
        in_gate = in_cone and accel <= p.pad_accel_max_m_s2
        self._prev, self._last_err, self._last_rel = (self._last_err, self._last_rel), err, rel
        vz_ref = 0.0
        if self.stage is Stage.APPROACH:
            vz_ref = self._toward(p.approach_m, p.descent_m_s, dt)
            at_height = abs(h - p.approach_m) <= p.at_height_m
            if self._held(at_height and in_cone and accel <= begin_accel, t_s, p.settle_s):
                self.attempt += 1
                self._go(Stage.DESCEND, t_s)
            elif t_s - self._stage_t0_s > p.approach_timeout_s:
                self.failure = (f"no gate at the approach height for {p.approach_timeout_s:g} s (held for "
                                f"{p.settle_s:g} s at a time): now {gate_text(err, rel, h, p, accel, begin_accel)}")
                self._go(Stage.FAILED, t_s)
        elif self.stage is Stage.CLIMB:
            vz_ref = self._toward(p.approach_m, p.climb_m_s, dt)
            if h >= p.approach_m - p.at_height_m:
                self._go(Stage.APPROACH, t_s)
        elif self.stage is Stage.DESCEND:
            if self._touched(t_s, h, rel_vz, landed, p.descent_m_s, held):  # down early: the pad's height was off
                self._touch(t_s, err, rel, rel_vz, landed)
            elif self._held(not in_gate and self._stopped_since_s is None, t_s, p.grace_s):
                self._abort(t_s, h, f"the gate was lost at {max(0.0, h):.2f} m: {gate_text(err, rel, h, p, accel)}")
            else:
                rate = p.descent_rate_m_s(h)
                self.h_ref_m = max(self.h_ref_m - rate * dt, h - p.lead_m)
                vz_ref = -rate
                if h < p.commit_m:
                    self._go(Stage.COMMITTED, t_s)
        elif self.stage is Stage.COMMITTED:
            if self._touched(t_s, h, rel_vz, landed, p.final_m_s, held):
                self._touch(t_s, err, rel, rel_vz, landed)
            elif t_s - self._stage_t0_s > p.commit_m / p.final_m_s + 10.0:
                self._abort(t_s, h, f"no touchdown {t_s - self._stage_t0_s:.0f} s after the commit height")
            elif err > p.abort_fraction * p.pad_radius_m and self._stopped_since_s is None:
                self._abort(t_s, h, f"off the pad at {max(0.0, h):.2f} m: {err:.2f} m from its centre "
                                    f"(at most {p.abort_fraction * p.pad_radius_m:.2f} m)")
            elif accel > p.pad_accel_max_m_s2 and self._stopped_since_s is None:
                self._abort(t_s, h, f"the pad accelerates at {accel:.1f} m/s^2 at {max(0.0, h):.2f} m (at most "
                                    f"{p.pad_accel_max_m_s2:g} m/s^2)")
            elif rel > p.touchdown_speed_m_s and self._stopped_since_s is None:
                self._abort(t_s, h, f"too fast for the pad at {max(0.0, h):.2f} m: {rel:.2f} m/s relative to it "
                                    f"(at most {p.touchdown_speed_m_s:.2f} m/s)")
            else:
                self.h_ref_m, vz_ref = h, -p.final_m_s
        elif self.stage is Stage.TOUCHDOWN:  # until the disarm: still pressed onto the deck
            self.h_ref_m, vz_ref = h, -p.final_m_s
        z = pad_enu_m[2] + self.h_ref_m
        x, y = pad_enu_m[0], pad_enu_m[1]
        if self.stage is Stage.TOUCHDOWN or (self._stopped_since_s is not None and self.stage is not Stage.CLIMB):
            # on the deck (or being confirmed there): no pull across it, only its motion fed forward; a vehicle
            # that tilts to chase the centre while it rests on the deck skids over it
            x, y = vehicle_enu_m[0], vehicle_enu_m[1]
        return Guidance(self.stage, (x, y, z), (pad_vel_enu_m_s[0], pad_vel_enu_m_s[1], pad_vel_enu_m_s[2] + vz_ref),
                        self.stage in (Stage.DESCEND, Stage.COMMITTED, Stage.TOUCHDOWN), True)

    def _pad_accel(self, t_s: float, v: Vec3) -> float:
        """The pad's horizontal acceleration: the change of its velocity over the last ACCEL_SPAN_S (long
        enough that a noisy feed's estimated velocity does not read as one; a ship that speeds up at
        3 m/s^2 shows within it)."""
        hist = self._pad_v
        hist.append((t_s, v[0], v[1]))
        while len(hist) > 2 and t_s - hist[1][0] >= ACCEL_SPAN_S:
            hist.popleft()
        t0, vx0, vy0 = hist[0]
        if t_s - t0 < 0.8 * ACCEL_SPAN_S:
            return self.pad_accel_m_s2
        self.pad_accel_m_s2 = math.hypot(v[0] - vx0, v[1] - vy0) / (t_s - t0)
        return self.pad_accel_m_s2

    def _touched(self, t_s: float, h_m: float, rel_vz: float, landed: bool, rate_m_s: float, held: bool) -> bool:
        """Touchdown: the autopilot says it is down, or a vehicle that was descending has stopped while told
        to descend: something holds it up (longer to be sure when the pad's height says it is not down yet,
        since the pad's or the vehicle's height estimate may be off by that much). ``held``: it has also
        stopped horizontally under a pad that moves on; then a height estimate that drifts up (PX4 SIH's rose
        at 0.1-0.2 m/s on the ground) is no climb."""
        p = self.params
        if rel_vz < -0.5 * rate_m_s:
            self._was_moving = True
        stopped = abs(rel_vz) <= p.still_m_s or (held and rel_vz >= -p.still_m_s)
        if rel_vz < -p.still_m_s:
            self._contact_vz = rel_vz  # the speed it last descended at: the one it touched down at (not a bounce)
            self._air = (self._last_err, self._last_rel)
        if not (stopped and self._was_moving):
            self._stopped_since_s = self._contact = None
        elif self._stopped_since_s is None:
            self._stopped_since_s = t_s
            self._contact = self._prev  # the last moment in the air: where it touched, before a ground drags it
        need_s = p.touchdown_s * (1.0 if h_m <= p.touchdown_m else 2.0)
        return landed or (self._stopped_since_s is not None and t_s - self._stopped_since_s >= need_s)

    def _touch(self, t_s: float, err: float, rel: float, rel_vz: float, landed: bool) -> None:
        how = "the autopilot's landed state" if landed else "descent stopped"
        # where and how fast it met the pad: the last moment in the air, not now. A ground that holds a vehicle
        # still while a virtual pad moves on (or a deck that drags it) would tell of a skid that never was
        if self._contact is not None:
            err, rel = self._contact
        elif self._air is not None:
            err, rel = self._air
        vz = self._contact_vz if not landed else min(rel_vz, self._contact_vz)
        self.touchdown = Touchdown(t_s, err, rel, vz, how)
        p = self.params
        if err > p.pad_radius_m:  # down, but not on the pad: no success, whatever happens next
            self.failure = f"touched down off the pad: {err:.2f} m from its centre (its radius {p.pad_radius_m:g} m)"
        elif rel > p.touchdown_speed_m_s:  # down, but skidding: it may slide off, or tip
            self.failure = (f"touched down at {rel:.2f} m/s relative to the pad (at most {p.touchdown_speed_m_s:g} "
                            f"m/s), {err:.2f} m from its centre")
        self._go(Stage.TOUCHDOWN, t_s)

    def _toward(self, h_goal_m: float, rate_m_s: float, dt: float) -> float:
        """h_ref moved toward ``h_goal_m`` at ``rate_m_s``; its rate."""
        step = max(-rate_m_s * dt, min(rate_m_s * dt, h_goal_m - self.h_ref_m))
        self.h_ref_m += step
        return step / dt if dt > 0 else 0.0

    def _pad_lost(self, t_s: float, dt: float, vehicle_enu_m: Vec3) -> Guidance:
        p = self.params
        if self._lost_xy is None:  # never seen: nothing to climb above
            self._lost_xy, self.pad_z_m = (vehicle_enu_m[0], vehicle_enu_m[1]), 0.0
        if self.stage is not Stage.PAD_LOST and not self.done:
            h = vehicle_enu_m[2] - self.pad_z_m
            self.aborts.append(Abort(t_s, self.attempt, h, "the pad stopped reporting"))
            self.h_ref_m = h if math.isnan(self.h_ref_m) else self.h_ref_m
            self._go(Stage.PAD_LOST, t_s)
        vz = 0.0
        if self.stage is Stage.PAD_LOST:
            vz = self._toward(max(p.approach_m, self.h_ref_m), p.climb_m_s, dt)
            h = vehicle_enu_m[2] - self.pad_z_m
            if h >= p.approach_m - p.at_height_m or t_s - self._stage_t0_s > p.approach_m / p.climb_m_s + 5.0:
                self.failure = "the pad stopped reporting"
                self._go(Stage.FAILED, t_s)
        x, y = self._lost_xy
        return Guidance(self.stage, (x, y, self.pad_z_m + self.h_ref_m), (0.0, 0.0, vz), False, False)

    def summary(self) -> dict:
        """The summary's ``landing`` object (JSON-ready)."""
        td = self.touchdown
        return {
            "result": ("landed" if td is not None and self.failure is None else "off the pad" if td is not None
                       else "failed" if self.stage is Stage.FAILED else self.stage.value),
            "attempts": self.attempt,
            "aborts": [{"t_s": round(a.t_s, 3), "attempt": a.attempt, "height_m": round(a.height_m, 3),
                        "why": a.why} for a in self.aborts],
            "failure": self.failure,
            "disarmed": self.disarmed,
            "touchdown": None if td is None else {
                "t_s": round(td.t_s, 3), "error_m": round(td.error_m, 4),
                "relative_speed_m_s": round(td.relative_speed_m_s, 4),
                "vertical_speed_m_s": round(td.vertical_speed_m_s, 4), "detected_by": td.how},
        }


def gate_text(err_m: float, rel_m_s: float, h_m: float, p: LandingParams, accel_m_s2: float = 0.0,
              accel_max_m_s2: float | None = None) -> str:
    """The gate's verdict in words: which of its limits is broken, with the numbers (the pad's acceleration
    against ``accel_max_m_s2``, the gate's own unless given: a descent's beginning allows less)."""
    parts = []
    limit = p.pad_accel_max_m_s2 if accel_max_m_s2 is None else accel_max_m_s2
    if accel_m_s2 > limit:
        parts.append(f"the pad accelerates at {accel_m_s2:.1f} m/s^2 (at most {limit:.3g})")
    if err_m > p.cone_m(h_m):
        parts.append(f"{err_m:.2f} m from the pad's centre (at most {p.cone_m(h_m):.2f} m here)")
    if rel_m_s > p.speed_m_s(h_m):
        parts.append(f"{rel_m_s:.2f} m/s relative to it (at most {p.speed_m_s(h_m):.2f} m/s here)")
    return " and ".join(parts) or f"{err_m:.2f} m and {rel_m_s:.2f} m/s, inside the gate"
