"""Obstacles: keep-out volumes with a margin, the repulsive half of the potential
field about each, a tangential term out of the local minima, and a safety filter.

The paper's law (eqs. 11-14) is the attractive half of an artificial potential
field: V = -grad |p_R - p_T|^2, saturated at V_max, and V_C = V_T + V. This
module adds, for each obstacle i with clearance rho_i (the distance from the
vehicle to the obstacle's surface, less its margin) and outward unit normal n_i:

1. **Repulsion** (Khatib 1986, FIRAS): inside the influence distance rho_0,

       U_i = eta / 2 (1/rho_i - 1/rho_0)^2,
       V_rep,i = -grad U_i = eta (1/rho_i - 1/rho_0) / rho_i^2 n_i,

   saturated at ``max_repulsion_m_s`` (at rho_i <= 0, the saturated value);
   zero beyond rho_0, and continuous with its gradient at rho_0.
2. **A way out of the local minima** (a vortex term): where the attraction
   and the repulsion cancel (a target straight behind a wall), pure APF stops.
   The part of the wanted velocity W = V_T + V that points into obstacle i,
   b_i = max(0, -W . n_i), is turned along the obstacle instead:

       V_vor,i = s_i w_i b_i t_i,   w_i = 1 - rho_i / rho_0 (clipped to [0, 1]),

   with t_i the horizontal unit tangent (z x n_i, normalised) and s_i = +-1
   the side of the obstacle the target is on, kept (hysteresis) while the
   vehicle stays inside rho_0, so that it does not chatter at the middle.
   A side chosen with the target on the other side can hold the vehicle still
   once the target has gone round: a **lasting stall** (``AvoidParams.stall_*``)
   chooses every side again from where the target is now (a timer: one slow
   moment at a reversal is not a stall).
3. **The safety filter** (the rule; the field is a preference): on the final
   V_C, the speed toward each obstacle, -V_C . n_i, is at most what the
   vehicle could still stop from in the room left, rho_i - buffer, after
   reacting for ``react_s`` and braking at ``brake_m_s2`` (``fence.stoppable_m_s``,
   the fence's own rule); inside the buffer it must fly away at
   ``retreat_gain_1_s`` (buffer - rho_i). Each bound is a half-space of
   velocities, and the filter's V_C is the nearest one to the field's that lies
   in all of them (with one bound broken: the excess removed along n_i; with
   more: Dykstra's alternating projections). Where they have no common point
   (the vehicle inside two margins that face each other), nothing toward any
   obstacle, and away from those whose buffer it is in. The ground is one more
   bound (no speed down added beyond what the height leaves room for). A moving
   obstacle (another vehicle, ``formation.py``) bounds the speed relative to it,
   and ``share`` of the bound is this vehicle's (the other keeps away too).

Shapes (all in the local ENU frame, metres): :class:`Sphere`, and extrusions
(:class:`Extrusion`) of a 2-D footprint (a :class:`Circle`: a vertical cylinder,
or a :class:`Polygon`: a box or a no-fly zone) between a floor and a ceiling.
Each gives its signed distance and outward normal (:meth:`clearance`).

Pure, except for the vortex's sides, which :class:`ObstacleField` keeps for one
flight or run (as ``preview.PreviewLaw`` keeps its integral).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Protocol

from .fence import stoppable_m_s
from .frames import Vec3

Vec2 = tuple[float, float]


class Footprint(Protocol):
    def signed_distance(self, e_m: float, n_m: float) -> tuple[float, Vec2]:
        """(the signed distance to the outline, m: < 0 inside; the outward unit normal)."""
        ...


@dataclass(frozen=True, slots=True)
class Circle:
    center_e_m: float
    center_n_m: float
    radius_m: float

    def signed_distance(self, e_m: float, n_m: float) -> tuple[float, Vec2]:
        de, dn = e_m - self.center_e_m, n_m - self.center_n_m
        r = math.hypot(de, dn)
        return r - self.radius_m, ((de / r, dn / r) if r > 1e-12 else (1.0, 0.0))


@dataclass(frozen=True, slots=True)
class Polygon:
    """A simple polygon, its vertices (east, north) in order (either way round)."""

    vertices_m: tuple[Vec2, ...]

    def __post_init__(self) -> None:
        if len(self.vertices_m) < 3:
            raise ValueError(f"a polygon needs at least 3 vertices, got {len(self.vertices_m)}")
        if abs(_signed_area(self.vertices_m)) < 1e-9:
            raise ValueError("a polygon's vertices must enclose an area (they are all on one line)")

    def signed_distance(self, e_m: float, n_m: float) -> tuple[float, Vec2]:
        vs = self.vertices_m
        best, nearest, inside = math.inf, vs[0], False
        for (ae, an), (be, bn) in zip(vs, vs[1:] + vs[:1], strict=True):
            if (an > n_m) != (bn > n_m) and e_m < ae + (n_m - an) * (be - ae) / (bn - an):
                inside = not inside  # a ray to the east crosses this edge
            ee, en = be - ae, bn - an
            k = ((e_m - ae) * ee + (n_m - an) * en) / (ee * ee + en * en)
            k = min(1.0, max(0.0, k))
            qe, qn = ae + k * ee, an + k * en
            d = math.hypot(e_m - qe, n_m - qn)
            if d < best:
                best, nearest = d, (qe, qn)
        if best > 1e-12:
            sign = -1.0 if inside else 1.0
            return sign * best, (sign * (e_m - nearest[0]) / best, sign * (n_m - nearest[1]) / best)
        return 0.0, _edge_normal(vs, nearest)


def _signed_area(vs: tuple[Vec2, ...]) -> float:
    return 0.5 * sum(a[0] * b[1] - b[0] * a[1] for a, b in zip(vs, vs[1:] + vs[:1], strict=True))


def _edge_normal(vs: tuple[Vec2, ...], on: Vec2) -> Vec2:
    """The outward normal of the edge that ``on`` lies on (a point exactly on the outline)."""
    ccw = _signed_area(vs) > 0
    for a, b in zip(vs, vs[1:] + vs[:1], strict=True):
        ee, en = b[0] - a[0], b[1] - a[1]
        length = math.hypot(ee, en)
        if length > 0 and abs((on[0] - a[0]) * en - (on[1] - a[1]) * ee) / length < 1e-9:
            return (en / length, -ee / length) if ccw else (-en / length, ee / length)
    return (1.0, 0.0)


class Obstacle(Protocol):
    @property
    def name(self) -> str: ...

    @property
    def margin_m(self) -> float: ...

    def clearance(self, p: Vec3) -> tuple[float, Vec3]:
        """(the distance from p to the surface, m: <= 0 inside; the outward unit normal)."""
        ...


def _check(name: str, margin_m: float, **lengths: float) -> None:
    if not (math.isfinite(margin_m) and margin_m >= 0):
        raise ValueError(f"obstacle {name}: the margin must be a finite number >= 0 m, got {margin_m!r}")
    for key, value in lengths.items():
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"obstacle {name}: {key} must be a finite number > 0, got {value!r}")


@dataclass(frozen=True, slots=True)
class Sphere:
    """``share``: the part of the filter's bound this vehicle may use: 1 for a still obstacle, 0.5 for
    another vehicle, which keeps away too (``formation.py``); ``reach_m``: its repulsion's reach, if not
    the field's (another vehicle's is short: its slot is near); ``velocity_enu_m_s``: another vehicle's,
    whose closing speed, not our own speed, is what the filter bounds."""

    center_m: Vec3
    radius_m: float
    margin_m: float = 0.5
    name: str = "sphere"
    share: float = 1.0
    reach_m: float | None = None  # the repulsion's own reach (None: the field's influence_m)
    velocity_enu_m_s: Vec3 = (0.0, 0.0, 0.0)  # a moving obstacle's: the filter bounds the speed relative to it

    def __post_init__(self) -> None:
        _check(self.name, self.margin_m, radius_m=self.radius_m)
        if not 0 < self.share <= 1:
            raise ValueError(f"obstacle {self.name}: share must be in (0, 1], got {self.share!r}")

    def clearance(self, p: Vec3) -> tuple[float, Vec3]:
        d = (p[0] - self.center_m[0], p[1] - self.center_m[1], p[2] - self.center_m[2])
        r = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        return r - self.radius_m, ((d[0] / r, d[1] / r, d[2] / r) if r > 1e-12 else (1.0, 0.0, 0.0))


@dataclass(frozen=True, slots=True)
class Extrusion:
    """A footprint between a floor and a ceiling (ENU up, m; the defaults: from the ground to
    the sky, i.e. unbounded): a vertical cylinder, a box, a no-fly zone."""

    footprint: Circle | Polygon
    floor_m: float = -math.inf
    ceiling_m: float = math.inf
    margin_m: float = 0.5
    name: str = "obstacle"

    def __post_init__(self) -> None:
        _check(self.name, self.margin_m)
        if not (self.floor_m < self.ceiling_m) or math.isnan(self.floor_m) or math.isnan(self.ceiling_m):
            raise ValueError(f"obstacle {self.name}: the floor must be below the ceiling, got {self.floor_m!r} "
                             f"and {self.ceiling_m!r}")
        if isinstance(self.footprint, Circle):
            _check(self.name, self.margin_m, radius_m=self.footprint.radius_m)

    def clearance(self, p: Vec3) -> tuple[float, Vec3]:
        s, (ne, nn) = self.footprint.signed_distance(p[0], p[1])
        below, above = self.floor_m - p[2], p[2] - self.ceiling_m
        sz, nz = (below, -1.0) if below > above else (above, 1.0)  # the vertical signed distance
        if s > 0 and sz > 0:  # beside and above (or below): the distance to the rim
            d = math.hypot(s, sz)
            return d, (ne * s / d, nn * s / d, nz * sz / d)
        if s >= sz:
            return s, (ne, nn, 0.0)
        return sz, (0.0, 0.0, nz)


def cylinder(center_en_m: Vec2, radius_m: float, floor_m: float = -math.inf, ceiling_m: float = math.inf,
             margin_m: float = 0.5, name: str = "cylinder") -> Extrusion:
    return Extrusion(Circle(center_en_m[0], center_en_m[1], radius_m), floor_m, ceiling_m, margin_m, name)


def box(min_m: Vec3, max_m: Vec3, margin_m: float = 0.5, name: str = "box") -> Extrusion:
    """An axis-aligned box (ENU)."""
    (e0, n0, u0), (e1, n1, u1) = min_m, max_m
    if not (e0 < e1 and n0 < n1 and u0 < u1):
        raise ValueError(f"obstacle {name}: min_m must be below max_m on every axis, got {min_m} and {max_m}")
    return Extrusion(Polygon(((e0, n0), (e1, n0), (e1, n1), (e0, n1))), u0, u1, margin_m, name)


def no_fly(points_m: tuple[Vec2, ...], floor_m: float = -math.inf, ceiling_m: float = math.inf,
           margin_m: float = 0.5, name: str = "no-fly zone") -> Extrusion:
    return Extrusion(Polygon(tuple(points_m)), floor_m, ceiling_m, margin_m, name)


def translated(ob: Obstacle, offset_enu_m: Vec3) -> Obstacle:
    """The same obstacle moved by an offset (the flight lifts the mission's frame by ``--alt-offset``)."""
    de, dn, du = offset_enu_m
    if isinstance(ob, Sphere):
        c = ob.center_m
        return replace(ob, center_m=(c[0] + de, c[1] + dn, c[2] + du))
    if isinstance(ob, Extrusion):
        fp = ob.footprint
        moved = (replace(fp, center_e_m=fp.center_e_m + de, center_n_m=fp.center_n_m + dn)
                 if isinstance(fp, Circle) else Polygon(tuple((e + de, n + dn) for e, n in fp.vertices_m)))
        return replace(ob, footprint=moved, floor_m=ob.floor_m + du, ceiling_m=ob.ceiling_m + du)
    raise TypeError(f"cannot move a {type(ob).__name__}")


@dataclass(frozen=True, slots=True)
class AvoidParams:
    """The field's and the filter's gains.

    influence_m: rho_0, the repulsion's reach beyond the margin, m.
    gain_m3_s: eta of the repulsion, m^3/s (0.15: 1.75 m/s at half of a 0.7 m reach).
    max_repulsion_m_s: the repulsion's saturation, m/s.
    vortex: turn the blocked part of the wanted velocity along the obstacle (point 2).
    buffer_m: the filter keeps this much room inside the margin's edge, m (its aim: lag overshoots).
    react_s, brake_m_s2: the vehicle's stopping, for the filter: this long at its speed, then braking.
    retreat_gain_1_s: inside the buffer, the speed away per metre in it, 1/s.
    excess_gain: measured faster toward an obstacle than its bound: asked for the bound less this x the excess.
    stall_s, stall_speed_m_s, stall_far_m: a lasting stall (point 2): so long, slower, a reachable target farther.
    accuracy_pad, accuracy_pad_max_m: the world's margins grow by this many times the position estimate's own
      horizontal accuracy (PX4's ESTIMATOR_STATUS.pos_horiz_accuracy), at most by this much, m (0: not).
    """

    influence_m: float = 0.7
    gain_m3_s: float = 0.15
    max_repulsion_m_s: float = 2.0
    vortex: bool = True
    buffer_m: float = 0.15
    react_s: float = 0.6
    brake_m_s2: float = 1.5
    retreat_gain_1_s: float = 1.0
    excess_gain: float = 1.0
    stall_s: float = 3.0
    stall_speed_m_s: float = 0.2
    stall_far_m: float = 1.0
    accuracy_pad: float = 2.0
    accuracy_pad_max_m: float = 1.0

    def __post_init__(self) -> None:
        for name in ("influence_m", "gain_m3_s", "max_repulsion_m_s", "react_s", "brake_m_s2", "retreat_gain_1_s",
                     "excess_gain", "stall_s", "stall_speed_m_s", "stall_far_m"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
        for name in NON_NEGATIVE_AVOID:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")

    def pad_m(self, horiz_accuracy_m: float) -> float:
        """How far the world's margins grow for an estimate this accurate (m; NaN, not reported: 0)."""
        if not math.isfinite(horiz_accuracy_m):
            return 0.0
        return min(self.accuracy_pad * max(0.0, horiz_accuracy_m), self.accuracy_pad_max_m)


NON_NEGATIVE_AVOID = ("buffer_m", "accuracy_pad", "accuracy_pad_max_m")  # the others are > 0


DEFAULT_AVOID = AvoidParams()
# per vehicle: the filter's stopping and excess gain, the field's reach and gain. The AR Drone's speed follows
# its tilt with a 1.5-2.2 s lag (ardrone-model.md): it stops late, a longer, stronger field turns it earlier, and
# the wind's push toward a margin is taken back 3x (1x crossed margins by up to 0.18 m in 0.65-0.87 m/s: 5 of
# 10,000 sweep runs). A multirotor under an autopilot's velocity loop stops about as ArduCopter's and PX4's
# defaults do; a short, soft field leaves its tracking away from the obstacle nearer what it was (ArduCopter
# SITL, circle_pole: 1.07-1.22 of the obstacle-free RMS, 1.31-1.45 with the AR Drone's; studies/obstacles.py)
VEHICLE_AVOID = {
    "ardrone": {"react_s": 1.5, "brake_m_s2": 0.8, "influence_m": 1.5, "gain_m3_s": 0.5, "excess_gain": 3.0},
    "multirotor": {"react_s": 0.6, "brake_m_s2": 1.5, "influence_m": 0.7, "gain_m3_s": 0.15},
}


def avoid_params_for(vehicle: str, gains: dict | None = None) -> AvoidParams:
    """The field's and the filter's parameters for an "ardrone" or a "multirotor" (``gains``: a mission's
    ``avoidance`` overrides of the field's gains)."""
    return AvoidParams(**{**VEHICLE_AVOID[vehicle], **(gains or {})})


@dataclass(frozen=True, slots=True)
class Avoidance:
    """What the obstacles did to one V_C (ENU m/s), for logs and plots."""

    repulsion_enu_m_s: Vec3
    vortex_enu_m_s: Vec3
    filtered_enu_m_s: Vec3  # what the safety filter removed (its correction, added)
    clearance_m: float  # the smallest distance less the margin (not its pad) of any obstacle; inf without any


NO_AVOIDANCE = Avoidance((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), math.inf)


def _dot(a: Vec3, b: Vec3) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _axpy(a: Vec3, k: float, b: Vec3) -> Vec3:
    return (a[0] + k * b[0], a[1] + k * b[1], a[2] + k * b[2])


@dataclass
class VortexMemory:
    """What the vortex keeps: each obstacle's side (by index), since when it stalled, how often re-chosen."""

    sides: dict[int, float] = field(default_factory=dict)
    stalled_since_s: float | None = None
    rechosen: int = 0


@dataclass
class ObstacleField:
    """The obstacles of one flight or run, and the vortex's memory.

    ``pad_m``: the world's margins grow by this much (the position estimate's uncertainty, AvoidParams.pad_m):
    the field and the filter keep the grown margins, the clearance reported is to the margin itself. The
    world's obstacles are the first ``world_count`` (None: all); the rest are other vehicles (``with_others``),
    whose positions are estimates too, so not padded."""

    obstacles: tuple[Obstacle, ...]
    params: AvoidParams = DEFAULT_AVOID
    memory: VortexMemory = field(default_factory=VortexMemory)
    floor_m: float | None = 0.0  # the ground (ENU up, m): the filter never sends the vehicle through it
    pad_m: float = 0.0
    world_count: int | None = None

    def with_obstacles(self, obstacles: tuple[Obstacle, ...]) -> ObstacleField:
        """These obstacles instead (the same ones, moved), the vortex's memory kept."""
        return ObstacleField(obstacles, self.params, self.memory, self.floor_m, self.pad_m)

    def with_others(self, others: tuple[Obstacle, ...]) -> ObstacleField:
        """These obstacles and some more (other vehicles, this period), the vortex's memory kept."""
        return ObstacleField(self.obstacles + others, self.params, self.memory, self.floor_m, self.pad_m,
                             len(self.obstacles))

    def _pads(self) -> list[float]:
        world = len(self.obstacles) if self.world_count is None else self.world_count
        return [self.pad_m if i < world else 0.0 for i in range(len(self.obstacles))]

    def clearances(self, p: Vec3) -> list[tuple[float, Vec3]]:
        """Each obstacle's (rho, n) at p: its distance less its margin (grown by the pad), and its outward
        normal."""
        out = []
        for ob, pad in zip(self.obstacles, self._pads(), strict=True):
            d, n = ob.clearance(p)
            out.append((d - ob.margin_m - pad, n))
        return out

    def clearance_m(self, p: Vec3) -> float:
        """The smallest rho at p (< 0: inside a margin, grown by the pad); inf without obstacles."""
        return min((rho for rho, _ in self.clearances(p)), default=math.inf)

    def approach_limit_m_s(self, rho_m: float) -> float:
        """The largest speed toward an obstacle at clearance rho (negative: away at least that fast)."""
        pp = self.params
        room = rho_m - pp.buffer_m
        if room < 0:
            return pp.retreat_gain_1_s * room
        return stoppable_m_s(room, pp.react_s, pp.brake_m_s2)

    def shape(self, p: Vec3, vc: Vec3, wanted: Vec3, target: Vec3, v: Vec3 | None = None,
              speed_limit_m_s: float | None = None, t_s: float | None = None) -> tuple[Vec3, Avoidance]:
        """V_C with the repulsion and the vortex added (``wanted``: V_T + V, ``target``: p_T, ``v``: the
        vehicle's measured velocity, all ENU), then filtered; and what each part did.

        ``speed_limit_m_s``: the horizontal speed the law's output keeps V_C's direction within (the paper's
        eqs. 17-18 scale |V_Cr| down to 1 m/s). The field's V_C is scaled to it *before* the filter: scaled
        after, a large V_C along an obstacle would shrink the filter's retreat from it with the rest.
        ``t_s``: the time (s), for the lasting stall's timer (None, or no ``v``: none)."""
        if not self.obstacles:
            return vc, NO_AVOIDANCE
        pp, near = self.params, self.clearances(p)
        sides = self.memory.sides
        if t_s is not None and v is not None:
            self._watch_stall(t_s, p, v, target)
        rep, vor = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        for i, ((rho, n), ob) in enumerate(zip(near, self.obstacles, strict=True)):
            reach = getattr(ob, "reach_m", None) or pp.influence_m
            if rho >= reach:
                sides.pop(i, None)
                continue
            if rho > 0:
                push = min(pp.gain_m3_s * (1.0 / rho - 1.0 / reach) / (rho * rho), pp.max_repulsion_m_s)
            else:
                push = pp.max_repulsion_m_s
            rep = _axpy(rep, push, n)
            blocked = -_dot(wanted, n)
            h = math.hypot(n[0], n[1])
            if pp.vortex and blocked > 0 and h > 1e-6:
                t = (-n[1] / h, n[0] / h, 0.0)  # counter-clockwise about the obstacle, seen from above
                side = sides.get(i) or self._side(t, p, target, vc)
                sides[i] = side
                w = min(1.0, max(0.0, 1.0 - rho / reach))
                vor = _axpy(vor, side * w * blocked, t)
        raw = _axpy(_axpy(vc, 1.0, rep), 1.0, vor)
        h = math.hypot(raw[0], raw[1])
        if speed_limit_m_s is not None and h > speed_limit_m_s:
            raw = (raw[0] * speed_limit_m_s / h, raw[1] * speed_limit_m_s / h, raw[2])
        safe = self.filter(near, raw, v, p, asked_down_m_s=-vc[2])
        to_margin = min(rho + pad for (rho, _), pad in zip(near, self._pads(), strict=True))
        return safe, Avoidance(rep, vor, _axpy(safe, -1.0, raw), to_margin)

    def _watch_stall(self, t_s: float, p: Vec3, v: Vec3, target: Vec3) -> None:
        """A lasting stall (point 2): the sides forgotten, chosen again this call; the timer starts again."""
        pp, mem = self.params, self.memory
        stalled = (bool(mem.sides) and math.hypot(v[0], v[1]) < pp.stall_speed_m_s
                   and math.hypot(target[0] - p[0], target[1] - p[1]) > pp.stall_far_m
                   and self.clearance_m(target) >= 0.0)  # a target inside a margin: its nearest point is right
        if not stalled or mem.stalled_since_s is None or t_s < mem.stalled_since_s:
            mem.stalled_since_s = t_s if stalled else None
        elif t_s - mem.stalled_since_s >= pp.stall_s:
            mem.sides.clear()
            mem.stalled_since_s, mem.rechosen = t_s, mem.rechosen + 1

    @staticmethod
    def _side(t: Vec3, p: Vec3, target: Vec3, vc: Vec3) -> float:
        """The way round: toward the target's side; on the line through the obstacle, the way V_C leans."""
        lean = t[0] * (target[0] - p[0]) + t[1] * (target[1] - p[1])
        if abs(lean) < 0.1:
            lean = _dot(t, vc)
        return -1.0 if lean < -1e-9 else 1.0

    def limit_accel(self, p: Vec3, a: Vec3) -> Vec3:
        """An acceleration fed forward, without its part toward any obstacle within the reach."""
        for rho, n in self.clearances(p):
            toward = -_dot(a, n)
            if rho < self.params.influence_m and toward > 0:
                a = _axpy(a, toward, n)
        return a

    def limit(self, p: Vec3, vc: Vec3, v: Vec3 | None = None) -> Vec3:
        """The safety filter alone, on a V_C at p (``v``: the measured velocity)."""
        return self.filter(self.clearances(p), vc, v, p) if self.obstacles else vc

    def filter(self, near: list[tuple[float, Vec3]], vc: Vec3, v: Vec3 | None = None,
               p: Vec3 | None = None, asked_down_m_s: float | None = None) -> Vec3:
        """Point 3 of the module docstring on each obstacle's (rho, n); with the measured velocity v, an
        excess toward an obstacle is taken back. With p, the ground is one more bound (no speed down added
        beyond its room: a retreat from above goes round, not into it), except a descent the law asked
        for itself (``asked_down_m_s``, a landing's; by default V_C's own)."""
        ground = []
        if p is not None and self.floor_m is not None:
            room = self.approach_limit_m_s(p[2] - self.floor_m + self.params.buffer_m)
            asked = -vc[2] if asked_down_m_s is None else asked_down_m_s
            ground.append((max(0.0, room, asked), (0.0, 0.0, 1.0)))
        plain, strict = list(ground), list(ground)  # without and with the measured speed's excess taken back
        for (rho, n), ob in zip(near, self.obstacles, strict=True):
            allowed = self.approach_limit_m_s(rho)
            if allowed > 0:
                allowed *= getattr(ob, "share", 1.0)
            moving = getattr(ob, "velocity_enu_m_s", (0.0, 0.0, 0.0))  # the bound is on the relative speed
            plain.append((allowed - _dot(moving, n), n))
            if v is not None:
                toward = _dot(moving, n) - _dot(v, n)
                allowed -= self.params.excess_gain * max(0.0, toward - allowed)
            strict.append((allowed - _dot(moving, n), n))
        for bounds in (strict, plain):  # the excess asks for a retreat the other bounds may not leave room for
            x = _nearest_within(vc, bounds)
            if x is not None:
                return x
        # no V_C meets them all: nothing toward any obstacle, and away from those inside their buffer
        out = (0.0, 0.0, 0.0)
        for allowed, n in plain:
            if allowed < 0:
                out = _axpy(out, -allowed, n)
        return out


def _nearest_within(vc: Vec3, bounds: list[tuple[float, Vec3]]) -> Vec3 | None:
    """The nearest velocity to vc whose speed along -n is at most ``allowed`` for every (allowed, n), or
    None where the passes find none (the half-spaces have no common point)."""
    active = [(allowed, n) for allowed, n in bounds if -_dot(vc, n) > allowed + 1e-12]
    if not active:
        return vc
    if len(active) == 1:  # the excess removed along its normal, if that breaks no other bound
        allowed, n = active[0]
        x = _axpy(vc, -_dot(vc, n) - allowed, n)
        if all(-_dot(x, m) <= a + 1e-9 for a, m in bounds):
            return x
    # Dykstra's alternating projections onto the half-spaces: they converge to the nearest common point
    x, carry = vc, [(0.0, 0.0, 0.0)] * len(bounds)
    for _ in range(60):
        for i, (allowed, n) in enumerate(bounds):
            y = _axpy(x, 1.0, carry[i])
            excess = -_dot(y, n) - allowed
            x = _axpy(y, excess, n) if excess > 0 else y
            carry[i] = _axpy(y, -1.0, x)
        if all(-_dot(x, n) <= allowed + 1e-9 for allowed, n in bounds):
            return x
    return None


def clearance_record(t_s, positions_enu_m, obstacles: tuple[Obstacle, ...]) -> dict:
    """Over a run's samples (times s, positions ENU m): the smallest clearance (distance to the nearest
    margin, m; < 0 inside one) and the time spent inside a margin (s, each sample for its own period)."""
    field = ObstacleField(tuple(obstacles))
    rho = [field.clearance_m(tuple(p)) for p in positions_enu_m]
    inside = sum(float(t_s[k] - t_s[k - 1]) for k in range(1, len(rho)) if rho[k] < 0)
    return {"min_clearance_m": min(rho, default=math.inf), "inside_margin_s": inside}
