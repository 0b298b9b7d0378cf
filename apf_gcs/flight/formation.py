"""A formation flown live: one target, N vehicles, each its own :class:`~apf_gcs.flight.machine.Flight`
on its own link, all in one event loop (``tools/formation_live.py``). The hub is what they share.

* **One world frame.** Each autopilot has its own local frame, about its own origin. The formation's
  world frame is the mission's: about a given geodetic origin (``reference``: the bundled simulators'
  common home), or else vehicle 1's local frame, as a single flight's mission is. Vehicle i's origin in
  it comes from the geodetic origins (each from its HOME_POSITION, less home's local position:
  ``frames.local_origin``), so a position p_i in vehicle i's frame is p_i + o_i in the world's; vehicle
  i is given its slot's point p at p - o_i. Horizontally only: a mission's heights are each vehicle's
  own, above its own origin, as in a single flight (two GPS altitudes disagree by a metre: PX4 SIH's did).
* **One clock.** The vehicles boot at different times, so the mission's time is the wall clock (times
  the speed-up), its 0 the moment the last vehicle began tracking. Until then every tracking vehicle
  flies to its slot about the target's start.
* **Slots and separation** are ``core.formation``'s: the assignment, the heading frame, and every other
  vehicle an obstacle to each (a moving sphere, its margin the minimum separation), handed to each
  flight with its target sample (``TargetSample.others``), so its field and safety filter keep clear.
  Each other vehicle is where its newest position says, carried on by its velocity for the time since
  it arrived; the pair's margin grows by their estimates' reported accuracy; and a vehicle whose track
  is not running (it takes off, or has ended) leaves the whole closing bound to the one that is.
* **A vehicle lost** (its flight ended before the formation's: a lost link, a takeover, its fence, its
  watchdog) stops the target where it is: the others hold their slots, the lost one stays an obstacle
  where it was last seen, and after ``hold_s`` of vehicle time the others end with their end action
  (``FormationBroken``, exit 13). Nobody flies into the gap.
* **A feed's target** (``feed``: a local positioning feed, motion capture or another MAVLink system, in
  the world frame) instead of the mission's: the slots are about its newest sample, the heading frame
  follows its measured course (``Formation``'s rate-limited follower: no path is known ahead, so no
  look-ahead either), and a stale feed gives no sample, so that every flight holds as a single flight
  does and ends with "target lost" (exit 6) after ``--target-lost-end``. A vehicle lost stops the slots
  about where the target was then. The mission file still gives the slots, the obstacles and, for the
  bundled simulators, where the vehicles boot (about its start).

Clock-free: every method takes the wall time it is asked at (``now``), as the machine does.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

from apf_gcs.core import frames
from apf_gcs.core.formation import Formation, FormationParams, KnownCourse, assign, neighbours, slot_point
from apf_gcs.core.frames import Vec3
from apf_gcs.core.mission import Trajectory

from .targets import LookAhead, TargetBase, TargetSample, TargetSource

ZERO: Vec3 = (0.0, 0.0, 0.0)
AIM_PERIOD_S = 0.02  # the slots are made again after this much mission time (s; vehicle s while it waits)
TURN_SPAN_S = 0.1  # the known course's rate is taken over +-this (s)
COURSE_GRID_S = 0.01  # the known course's grid (s)
MAX_CARRY_S = 0.5  # another vehicle's newest position is carried on by its velocity for at most this (vehicle s)
MAX_PAD_M = 1.0  # the separation's margin grows by the two estimates' accuracy, at most this much (m)


@dataclass
class Member:
    """One vehicle of the formation, as the hub sees it."""

    index: int  # 0-based; vehicle index + 1 in what is said
    flight: object | None = None  # its Flight, once its session exists
    origin_enu_m: Vec3 | None = None  # its local origin in the world frame (vehicle 1's), once known
    last_seen: tuple[Vec3, Vec3] | None = None  # (position, velocity) in the world frame, newest
    lost: str | None = None  # why it left the formation

    @property
    def name(self) -> str:
        return f"vehicle {self.index + 1}"


@dataclass
class SeparationLog:
    """The nearest two vehicles over the formation's flight (world frame), and the time spent nearer
    than the minimum separation (wall time times the speed-up: vehicle seconds)."""

    min_separation_m: float = math.inf
    inside_s: float = 0.0
    _last: float | None = None
    samples: int = 0

    def add(self, t_s: float, distance_m: float, limit_m: float) -> None:
        if self._last is not None and distance_m < limit_m and 0 < t_s - self._last <= 1.0:
            self.inside_s += t_s - self._last
        self._last = t_s
        self.min_separation_m = min(self.min_separation_m, distance_m)
        self.samples += 1


@dataclass
class FormationHub:
    """What the N flights of one formation share: the target, the slots, the vehicles' world positions."""

    traj: Trajectory
    slots_m: list[Vec3]
    params: FormationParams
    speedup: float = 1.0
    alt_offset_m: float = 0.0
    hold_s: float = 10.0  # after a loss, the others hold their slots this long (vehicle s), then end
    reference: Vec3 | None = None  # the world (mission) frame's geodetic origin; None: vehicle 1's origin
    duration_s: float | None = None  # the formation's mission time (default the mission's; a feed's: none)
    feed: TargetSource | None = None  # a feed's target source (its samples in the world frame); None: the mission's
    members: list[Member] = field(default_factory=list)
    stats: Counter = field(default_factory=Counter)

    def __post_init__(self) -> None:
        self.formation = Formation(self.slots_m, self.params)
        # the assignment's first call imports scipy.optimize (0.5-1 s): here, before any link is open, not in
        # the first setpoint's period (a stall that long lost PX4's offboard signal: it failed safe)
        assign([(0.0, 0.0, 0.0)], [(0.0, 0.0, 0.0)])
        self.members = [Member(i) for i in range(len(self.slots_m))]
        # who runs the separation filter now (its track runs): the others leave it all to those that do
        self.cooperating = [False] * len(self.members)
        self.t0_mono: float | None = None  # the mission's time 0, wall
        self.frozen_s: float | None = None  # the mission time the target stopped at (a vehicle lost)
        self.lost_at_mono: float | None = None
        self.separation = SeparationLog()
        self.ended_by_formation: set[int] = set()  # the vehicles the formation itself ended (not lost)
        self.slot_errors_m: list[list[float]] = [[] for _ in self.members]  # while it runs, from start_delay_s
        # (mission t, wall time, each vehicle's slot: world), as last made
        self._aims: tuple[float, float, list[tuple[Vec3, Vec3]]] | None = None
        # the course on a grid of COURSE_GRID_S: it turns by 45 deg/s at most, 0.45 deg in one
        self.course = KnownCourse(lambda t: self.traj.at(t)[0], self.params, grid_s=COURSE_GRID_S)
        self._latest_s = 0.0  # the latest mission time asked for
        self._held_target: Vec3 | None = None  # a feed's target where it was when a vehicle was lost
        self._homed = False  # the feed converts global positions about the world frame's origin
        self._stale = False  # the feed's target had no fresh sample when last asked

    # --- the clock ---------------------------------------------------------------------
    def mission_time_s(self, now: float) -> float:
        """The mission's time at wall time ``now``: never less than it was (the N flights ask in turn, each
        at its own message's arrival, and a batch read later may carry an earlier one)."""
        if self.t0_mono is None:
            return 0.0
        t = max((now - self.t0_mono) * self.speedup, self._latest_s)
        self._latest_s = t
        return min(t, self.frozen_s) if self.frozen_s is not None else t

    @property
    def running(self) -> bool:
        return self.t0_mono is not None and self.frozen_s is None

    def complete(self, now: float) -> bool:
        """The mission's duration is flown (and nobody was lost); a feed's target has none but --duration."""
        duration = self.duration_s if self.duration_s is not None else (
            math.inf if self.feed is not None else self.traj.duration_s)
        return self.running and self.mission_time_s(now) >= duration

    # --- the frames ----------------------------------------------------------------------
    def _origin(self, m: Member) -> Vec3 | None:
        """Member m's local origin in the world frame: known once its home (and vehicle 1's) is."""
        if m.origin_enu_m is not None:
            return m.origin_enu_m
        home = getattr(getattr(m.flight, "v", None), "home", None)
        if home is None:
            return None
        origin = frames.local_origin(home.lat_deg, home.lon_deg, home.alt_m, home.local_ned_m)
        if self.reference is None and m.index == 0:
            self.reference = origin
        if self.reference is None:
            return None
        e, n, _ = frames.origin_offset_enu_m(origin, self.reference)
        m.origin_enu_m = (e, n, 0.0)  # heights: each vehicle's own, above its own origin (as a single flight's)
        return m.origin_enu_m

    def _world(self, m: Member) -> tuple[Vec3, Vec3] | None:
        """Member m's position and velocity in the world frame, if known (else where it was last seen)."""
        v = getattr(m.flight, "v", None)
        o = self._origin(m)
        if v is None or v.position_enu_m is None or o is None:  # (a lost link: where it was last seen)
            return m.last_seen
        p = v.position_enu_m
        m.last_seen = ((p[0] + o[0], p[1] + o[1], p[2] + o[2]), v.steer_velocity_enu_m_s)
        return m.last_seen

    # --- the slots -----------------------------------------------------------------------
    def _target(self, t_s: float, now: float) -> tuple[Vec3, Vec3] | None:
        """The target (world frame) at mission time t_s, wall time now; None: a feed's, and it is stale."""
        fed, v = self._fed(now) if self.feed is not None else self.traj.at(t_s)
        if fed is None:
            return None
        return (fed[0], fed[1], fed[2] + self.alt_offset_m), (v if self.running else ZERO)

    def _fed(self, now: float) -> tuple[Vec3 | None, Vec3]:
        """A feed's newest sample, carried forward (world frame); where it was at a loss; (None, 0): stale."""
        self._stale = False
        assert self.feed is not None
        if self._held_target is not None:
            return self._held_target, ZERO
        if not self._homed and self.reference is not None:
            self.feed.set_home(*self.reference)  # global positions (MAVLink) about the world frame's origin
            self._homed = True
        s = self.feed.sample(0.0, now)
        if s is None:
            self.stats["target_stale"] += 1
            self._stale = True
            return None, ZERO
        return s.position_enu_m, s.velocity_enu_m_s

    def _course_lead_s(self) -> float:
        """How far a feed's measured course lags (s): its velocity estimate's time constant (the finite
        difference's half a sample is small beside it); 0 where the feed gives its velocity, or a mission's."""
        est = getattr(self.feed, "est", None)
        return 0.0 if est is None or est.given_v is not None else est.tau_s

    def turn_rate(self, t_s: float) -> float | None:
        """The known course's rate at t_s (rad/s), over +-TURN_SPAN_S: the heading frame's, for the slots'
        velocities (their omega x r), whenever the flights happen to ask; 0 while the target waits; None for a
        feed's target (the formation follows its measured course)."""
        if self.feed is not None:
            return None
        if not self.running:
            return 0.0
        return frames.wrap_pi(self.course(t_s + TURN_SPAN_S) - self.course(t_s - TURN_SPAN_S)) / (2 * TURN_SPAN_S)

    def aims(self, now: float) -> list[tuple[Vec3, Vec3]] | None:
        """Every vehicle's slot (point, velocity: world) now; None until every vehicle's position is known.
        Made once per AIM_PERIOD_S of mission time (the N flights ask in turn, each at its own moment), or
        of vehicle time while the target waits (its mission time stands still)."""
        t = self.mission_time_s(now)
        if self._aims is not None:
            made_t, made_now, made = self._aims
            since_s = t - made_t if self.running else (now - made_now) * self.speedup
            if 0 <= since_s < AIM_PERIOD_S:
                return made
        states = [self._world(m) for m in self.members]
        if any(s is None for s in states) or (target_now := self._target(t, now)) is None:
            return None
        target, vel = target_now
        positions = [s[0] for s in states]  # type: ignore[index]
        course = self.course(t) if self.feed is None else None
        aims = self.formation.update(t, target, vel, positions, course, self.turn_rate(t), self._course_lead_s())
        if not self.running:  # the target waits at its start, or where it stopped: the slots are still
            aims = [(p, ZERO) for p, _ in aims]
        nearest = min((math.dist(a, b) for i, a in enumerate(positions) for b in positions[i + 1:]), default=math.inf)
        self.separation.add(now * self.speedup, nearest, self.params.min_separation_m)
        if self.running and t >= self.traj.start_delay_s:
            for errs, p, (aim, _) in zip(self.slot_errors_m, positions, aims, strict=True):
                errs.append(math.dist(p, aim))
        self._aims = (t, now, aims)
        return aims

    def sample(self, i: int, now: float) -> TargetSample | None:
        """Vehicle i's target now, in its own frame, with the other vehicles as its moving obstacles."""
        m = self.members[i]
        aims, o = self.aims(now), self._origin(m)
        if aims is None and self._stale:
            return None  # a stale feed: the flight's own reaction to a lost target (it holds, then ends)
        if aims is None or o is None:
            self.stats["waiting_for_positions"] += 1
            return self._hold_here(m)
        p, v = aims[i]
        ahead = self.mission_time_s(now) - self._aims[0] if self._aims is not None else 0.0  # since they were made
        states = [self._seen_now(x, now) for x in self.members]
        local = [None if s is None else ((s[0][0] - o[0], s[0][1] - o[1], s[0][2] - o[2]), s[1]) for s in states]
        others = neighbours(i, local, self.params, self.cooperating, [self._pad_m(m, x) for x in self.members])
        return TargetSample(tuple(a + b * ahead - c for a, b, c in zip(p, v, o, strict=True)),  # type: ignore[arg-type]
                            v, others=others, mission_origin_enu_m=(-o[0], -o[1], -o[2]))

    def _seen_now(self, m: Member, now: float) -> tuple[Vec3, Vec3] | None:
        """Member m's position now (world frame): its newest, carried on by its velocity for the time since it
        arrived (vehicle s, at most MAX_CARRY_S: an older one is a lost link's, where it was last seen)."""
        seen = self._world(m)
        rx = getattr(getattr(m.flight, "v", None), "position_rx_s", None)
        if seen is None or rx is None:
            return seen
        age = (now - rx) * self.speedup
        if not 0.0 < age <= MAX_CARRY_S:
            return seen
        (p, v) = seen
        return (p[0] + v[0] * age, p[1] + v[1] * age, p[2] + v[2] * age), v

    def _pad_m(self, m: Member, other: Member) -> float:
        """How far the pair's margin grows: their estimates' reported accuracies, taken as independent (m)."""
        acc = [getattr(getattr(x.flight, "v", None), "horiz_accuracy_m", math.nan) for x in (m, other)]
        acc = [a if isinstance(a, float) and math.isfinite(a) and a > 0 else 0.0 for a in acc]
        return min(math.hypot(*acc), MAX_PAD_M)

    def _hold_here(self, m: Member) -> TargetSample | None:
        """Before every position is known: the vehicle holds where it is (no slot yet to fly to)."""
        v = getattr(m.flight, "v", None)
        if v is None or v.position_enu_m is None:
            return None
        return TargetSample(v.position_enu_m, ZERO)

    def lookahead(self, i: int, now: float, dt_s: float) -> tuple[Vec3, Vec3]:
        """Vehicle i's slot dt_s ahead (the preview law's): on the known path while the target moves,
        where it is while it waits (a mission's target only: a feed's future is not known)."""
        o = self._origin(self.members[i]) or ZERO
        t = self.mission_time_s(now) + (dt_s if self.running else 0.0)
        known = self._target(t, now)
        assert known is not None  # (a mission's target: its path is known at every time)
        target, vel = known
        k = self.formation.assignment[i] if self.formation.assignment is not None else i
        p = slot_point(target, self.course(t), self.slots_m[k], self.params.frame)
        return (p[0] - o[0], p[1] - o[1], p[2] - o[2]), vel

    # --- the formation's life ------------------------------------------------------------
    def watch(self, now: float, tracking: list[bool], ended: list[str | None]) -> None:
        """Each vehicle's state: tracking (its track began), ended (why its flight ended, or None).
        Starts the clock once all track; a vehicle that ended before the formation stops the target."""
        self.cooperating = [t and why is None for t, why in zip(tracking, ended, strict=True)]
        for m, why in zip(self.members, ended, strict=True):
            if why is not None and m.lost is None and not self.complete(now):
                m.lost = why
                self.stats["vehicles_lost"] += 1
                if self.frozen_s is None:
                    self.frozen_s, self.lost_at_mono = self.mission_time_s(now), now
                    if self.feed is not None and self._aims is not None:  # the slots stay about it, still
                        self._held_target = self._fed(now)[0]
        if self.t0_mono is None and self.frozen_s is None and all(tracking):
            if all(self._origin(m) is not None for m in self.members):
                self.t0_mono = now

    def held_long_enough(self, now: float) -> bool:
        """A vehicle was lost and the others have held their slots for ``hold_s``."""
        return self.lost_at_mono is not None and (now - self.lost_at_mono) * self.speedup >= self.hold_s

    @property
    def lost(self) -> list[Member]:
        return [m for m in self.members if m.lost is not None]

    def summary(self) -> dict:
        """The formation's figures: each vehicle's slot RMS (world frame, while the target moved, from the
        mission's start_delay_s), the nearest two vehicles, the time nearer than the minimum separation."""
        rms = [math.sqrt(sum(e * e for e in errs) / len(errs)) if errs else None for errs in self.slot_errors_m]
        return {"slot_rms_m": rms, "slot_max_m": [max(errs) if errs else None for errs in self.slot_errors_m],
                "min_separation_m": self.separation.min_separation_m,
                "inside_separation_s": round(self.separation.inside_s, 3),
                "min_separation_limit_m": self.params.min_separation_m,
                "reassignments": self.formation.reassignments,
                "lost": [{"vehicle": m.index + 1, "why": m.lost} for m in self.lost],
                "origins_enu_m": [m.origin_enu_m for m in self.members],
                "formation_stats": dict(self.stats),
                **({"target_stats": dict(self.feed.stats)} if self.feed is not None else {})}


class SlotTarget(TargetBase):
    """Vehicle i's target source: its slot of the hub's formation (a flight's ``TargetSource``); nothing to
    receive: the hub is fed by the flights (and a feed's own run)."""

    name = "formation"

    def __init__(self, hub: FormationHub, index: int) -> None:
        super().__init__()
        self.hub, self.index = hub, index
        self._now = 0.0  # the wall time of the last sample: the look-ahead that follows it is from then

    def sample(self, vehicle_time_s: float, now_mono_s: float) -> TargetSample | None:
        self._now = now_mono_s
        return self.hub.sample(self.index, now_mono_s)

    @property
    def lookahead(self) -> LookAhead | None:
        """The slot ahead on the mission's known path (the preview law's); None for a feed's target."""
        return None if self.hub.feed is not None else self._ahead

    def _ahead(self, vehicle_time_s: float, dt_s: float) -> tuple[Vec3, Vec3]:
        return self.hub.lookahead(self.index, self._now, dt_s)
