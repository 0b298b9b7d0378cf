"""Several vehicles about one target: slots, their assignment, and the separation between vehicles.

A formation is a list of slots, each an offset from the target, either in ENU or in the target's
heading frame (x along its course, y to its left, z up: FLU about the course). Each vehicle
tracks its slot's point with the ordinary law (the slot's point is the target of eq. 11), and:

* **Assignment.** Vehicles are matched to slots by the least sum of squared distances (the
  Hungarian method, ``scipy.optimize.linear_sum_assignment``). For vehicles flying straight to
  their slots, that matching has no two paths crossing (two crossing paths could swap ends and
  be shorter in squares), so nobody flies across the group. It is made at the start and again
  whenever the heading frame has turned by more than ``reassign_turn_deg`` since the last one
  (the target turned round: the leading slots are now the trailing ones); ``reassignments``
  counts the times it changed.
* **The heading frame** follows the target's course, turned at most ``turn_rate_deg_s`` (a
  corner of the path turns the slots over a second or two, not at once), and held while the
  target is slower than ``heading_min_speed_m_s``. A mission's course is known ahead: the frame
  is then the chord of its path over +-``course_chord_s`` (a corner or the figure eight's change
  of turn spread over that), and the preview law looks ahead along the slot's own known path. A
  measured course lags the target's by its velocity estimate's lag: ``course_lead_s`` turns the
  frame on by the turn rate times that lag (a slot 2 m out trails by 2 m x omega x lag otherwise).
* **Separation.** Every other vehicle is an obstacle to each (``obstacles.Sphere`` about its
  position, its margin ``min_separation_m``, its reach ``reach_m``, ``share`` 0.5, moving at its
  measured velocity): the repulsion and the safety filter of ``obstacles.py`` keep them apart.
  The filter bounds the speed relative to the other vehicle, and each takes half of the closing
  speed the pair may have: two vehicles flying side by side are not slowed, two closing are
  each turned away by half. A vehicle that does not run the filter (taking off, landing, lost)
  leaves the whole bound to the one that does (``share`` 1).

Pure, except for the assignment and the heading, which :class:`Formation` keeps for a run.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .frames import Vec3, body_flu_to_world_enu, wrap_pi
from .shapes import Sphere

FRAMES = ("heading", "enu")
TURN_RATE_TAU_S = 0.5  # a measured course's turn rate, smoothed over this (s)


@dataclass(frozen=True, slots=True)
class FormationParams:
    """min_separation_m: no two vehicles nearer than this (centre to centre), m.
    reach_m: another vehicle's repulsion reaches this far beyond min_separation_m (short: slots are
        near each other, and a longer reach would push every vehicle off its slot), m.
    frame: the slots' frame, "heading" (FLU about the target's course) or "enu".
    reassign_turn_deg: reassign the slots when the heading frame has turned this much since.
    turn_rate_deg_s: the heading frame's largest turn rate.
    heading_min_speed_m_s: below this target speed the heading frame is held.
    course_chord_s: a known path's heading is its chord from t - this to t + this (offline 1.5 s left
        0.13 m of slot RMS on the figure eight, 3 s 0.04 m: the change of turn spread wider).
    max_slot_speed_m_s: a measured course (a feed's) turns the heading frame no faster than the outermost
        slot can follow at this speed beside the target's (the vehicles' --max-speed), m/s; inf: no bound."""

    min_separation_m: float = 1.0
    reach_m: float = 0.5
    frame: str = "heading"
    reassign_turn_deg: float = 90.0
    turn_rate_deg_s: float = 45.0
    heading_min_speed_m_s: float = 0.2
    course_chord_s: float = 3.0
    max_slot_speed_m_s: float = math.inf

    def __post_init__(self) -> None:
        if self.frame not in FRAMES:
            raise ValueError(f"frame must be one of {', '.join(FRAMES)}, got {self.frame!r}")
        for name in ("min_separation_m", "reach_m", "reassign_turn_deg", "turn_rate_deg_s", "heading_min_speed_m_s",
                     "course_chord_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        if not (isinstance(self.max_slot_speed_m_s, (int, float)) and self.max_slot_speed_m_s > 0):
            raise ValueError(f"max_slot_speed_m_s must be a number > 0, got {self.max_slot_speed_m_s!r}")


class KnownCourse:
    """A known path's course at a mission time (rad, ENU, from east): its chord from t - course_chord_s to
    t + course_chord_s (a corner, or the figure eight's change of turn, spread over that), the last one held
    where the target moves less than the heading needs. ``grid_s``: remembered on a grid of mission time
    this fine (a live formation asks at a few dozen times per setpoint, per vehicle); None: as asked."""

    def __init__(self, position_at: Callable[[float], Vec3], params: FormationParams,
                 grid_s: float | None = None) -> None:
        self.position_at, self.params, self.grid_s = position_at, params, grid_s
        self.held_rad = 0.0
        self._known: dict[int, float] = {}

    def __call__(self, t_s: float) -> float:
        key = None
        if self.grid_s is not None:
            key = round(t_s / self.grid_s)
            if (known := self._known.get(key)) is not None:
                return known
            t_s = key * self.grid_s
        h = self.params.course_chord_s
        (ae, an, _), (be, bn, _) = self.position_at(t_s - h), self.position_at(t_s + h)
        if math.hypot(be - ae, bn - an) >= 2 * h * self.params.heading_min_speed_m_s:
            self.held_rad = math.atan2(bn - an, be - ae)
        if key is not None:
            if len(self._known) > 100_000:  # bounded: a long flight forgets its past
                self._known.clear()
            self._known[key] = self.held_rad
        return self.held_rad


def slot_point(target_enu_m: Vec3, heading_rad: float, offset_m: Vec3, frame: str) -> Vec3:
    """A slot's point: the target plus the offset (in the heading frame: FLU about the course)."""
    x, y, z = body_flu_to_world_enu(offset_m, heading_rad) if frame == "heading" else offset_m
    return (target_enu_m[0] + x, target_enu_m[1] + y, target_enu_m[2] + z)


def slot_velocity(target_vel_enu_m_s: Vec3, heading_rad: float, turn_rate_rad_s: float, offset_m: Vec3,
                  frame: str) -> Vec3:
    """The slot point's velocity: the target's, plus the turning frame's omega x r."""
    if frame != "heading" or turn_rate_rad_s == 0.0:
        return target_vel_enu_m_s
    re, rn, _ = body_flu_to_world_enu(offset_m, heading_rad)
    return (target_vel_enu_m_s[0] - turn_rate_rad_s * rn, target_vel_enu_m_s[1] + turn_rate_rad_s * re,
            target_vel_enu_m_s[2])


def assign(vehicles_enu_m: list[Vec3], slots_enu_m: list[Vec3]) -> list[int]:
    """For each vehicle, the index of its slot: the matching with the least sum of squared distances."""
    from scipy.optimize import linear_sum_assignment

    cost = np.array([[sum((a - b) ** 2 for a, b in zip(p, q, strict=True)) for q in slots_enu_m]
                     for p in vehicles_enu_m])
    rows, cols = linear_sum_assignment(cost)
    out = [0] * len(vehicles_enu_m)
    for r, c in zip(rows, cols, strict=True):
        out[int(r)] = int(c)
    return out


def neighbours(i: int, states: Sequence[tuple[Vec3, Vec3] | None], params: FormationParams,
               cooperating: Sequence[bool] | None = None, pads_m: Sequence[float] | None = None) -> tuple[Sphere, ...]:
    """Vehicle i's obstacles for the separation: every other vehicle whose (position, velocity) is known.

    ``cooperating[j]``: vehicle j runs the same filter now (it tracks), so each of the pair keeps half of
    the closing speed the pair may have (``share`` 0.5); one that does not (it takes off, lands, or is
    lost: its autopilot flies it, or nobody does) leaves it all to vehicle i (share 1). Default: all do.
    ``pads_m[j]``: the pair's margin grows by this for the field and the filter (m: the two estimates' uncertainty;
    the clearance a flight reports stays to the minimum separation itself), default 0."""
    return tuple(Sphere(s[0], 1e-3, params.min_separation_m, name=f"vehicle {j + 1}",
                        share=0.5 if cooperating is None or cooperating[j] else 1.0, reach_m=params.reach_m,
                        velocity_enu_m_s=s[1], pad_m=pads_m[j] if pads_m is not None else 0.0)
                 for j, s in enumerate(states) if j != i and s is not None)


class Formation:
    """The slots of one run, who flies which, and the heading frame."""

    def __init__(self, slots_m: list[Vec3], params: FormationParams = FormationParams()) -> None:
        if not slots_m:
            raise ValueError("a formation needs at least one slot")
        self.slots_m, self.params = list(slots_m), params
        self.heading_rad: float | None = None
        self.turn_rate_rad_s = 0.0
        self.assigned_at_rad: float | None = None
        self.assignment: list[int] | None = None
        self.reassignments = 0  # how often the assignment changed (a target that turned round)
        self._last_t: float | None = None

    def _turn(self, t_s: float, target_vel_enu_m_s: Vec3) -> None:
        speed = math.hypot(target_vel_enu_m_s[0], target_vel_enu_m_s[1])
        course = math.atan2(target_vel_enu_m_s[1], target_vel_enu_m_s[0])
        dt = t_s - self._last_t if self._last_t is not None else 0.0
        self._last_t = t_s
        if self.heading_rad is None:
            self.heading_rad = course if speed >= self.params.heading_min_speed_m_s else 0.0
            return
        if speed < self.params.heading_min_speed_m_s or dt <= 0:
            self.turn_rate_rad_s = 0.0
            return
        step = self.turn_rate_bound_rad_s(speed) * dt
        turn = max(-step, min(step, wrap_pi(course - self.heading_rad)))
        self.heading_rad = wrap_pi(self.heading_rad + turn)
        # the rate smoothed: a sampled course moves in steps, one per sample, and the live hub's updates
        # fall between them, so turn / dt alone jumps from 0 to several times the rate (and the slots'
        # omega x r and the course's lead with it: the outer slots of a live feed's formation shook by 0.6 m)
        a = 1.0 - math.exp(-dt / TURN_RATE_TAU_S)
        self.turn_rate_rad_s += a * (turn / dt - self.turn_rate_rad_s)

    def turn_rate_bound_rad_s(self, target_speed_m_s: float) -> float:
        """The heading frame's largest turn rate: ``turn_rate_deg_s``, and no more than lets the outermost slot
        (radius r) fly the turn's omega x r beside the target within ``max_slot_speed_m_s`` (rad/s)."""
        bound = math.radians(self.params.turn_rate_deg_s)
        reach = max((math.hypot(s[0], s[1]) for s in self.slots_m), default=0.0)
        if reach > 0 and math.isfinite(self.params.max_slot_speed_m_s):
            bound = min(bound, max(0.0, self.params.max_slot_speed_m_s - target_speed_m_s) / reach)
        return bound

    def points(self, target_enu_m: Vec3, heading_rad: float | None = None) -> list[Vec3]:
        h = self.heading_rad if heading_rad is None else heading_rad
        return [slot_point(target_enu_m, h or 0.0, s, self.params.frame) for s in self.slots_m]

    def update(self, t_s: float, target_enu_m: Vec3, target_vel_enu_m_s: Vec3,
               vehicles_enu_m: list[Vec3], known_course_rad: float | None = None,
               known_turn_rate_rad_s: float | None = None, course_lead_s: float = 0.0) -> list[tuple[Vec3, Vec3]]:
        """Each vehicle's target this period: its slot's point and velocity (ENU). ``known_course_rad``: a
        mission's course now, from its known path: the heading frame is then the course itself (the
        preview law's look-ahead, along the same known path, smooths its turns), not a rate-limited
        follower of the sampled velocity; ``known_turn_rate_rad_s``: that course's rate, if known (else
        from the last update's course: right for updates a fixed period apart, as offline);
        ``course_lead_s``: without a known course, the sampled velocity's lag (s): the slots are placed
        that far on along the frame's turn (module docstring)."""
        if known_course_rad is not None and self.params.frame == "heading":
            last_t, last_h = self._last_t, self.heading_rad
            self.heading_rad, self._last_t = known_course_rad, t_s
            dt = t_s - last_t if last_t is not None else 0.0
            if known_turn_rate_rad_s is not None:
                self.turn_rate_rad_s = known_turn_rate_rad_s
            else:
                self.turn_rate_rad_s = wrap_pi(known_course_rad - last_h) / dt if last_h is not None and dt > 0 else 0.0
        else:
            self._turn(t_s, target_vel_enu_m_s)
        assert self.heading_rad is not None
        lead = self.turn_rate_rad_s * course_lead_s if known_course_rad is None else 0.0
        slot_heading = wrap_pi(self.heading_rad + lead)
        points = self.points(target_enu_m, slot_heading)
        turned = (abs(wrap_pi(self.heading_rad - self.assigned_at_rad)) if self.assigned_at_rad is not None
                  else math.inf)
        turning = self.params.frame == "heading" and turned > math.radians(self.params.reassign_turn_deg)
        if self.assignment is None or turning:
            new = assign(vehicles_enu_m, points)
            self.reassignments += self.assignment is not None and new != self.assignment
            self.assignment, self.assigned_at_rad = new, self.heading_rad
        return [(points[k], slot_velocity(target_vel_enu_m_s, slot_heading, self.turn_rate_rad_s,
                                          self.slots_m[k], self.params.frame)) for k in self.assignment]
