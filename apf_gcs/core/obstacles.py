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

The shapes (spheres, cylinders, boxes, no-fly zones) and their distances are
``shapes.py``'s. Where the autopilot reports its position estimate's accuracy, the
world's margins grow with it (``AvoidParams.pad_m``): the margin is meant for the
vehicle, not its estimate.

Pure, except for the vortex's sides, which :class:`ObstacleField` keeps for one
flight or run (as ``preview.PreviewLaw`` keeps its integral).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .fence import stoppable_m_s
from .frames import Vec3
from .shapes import Obstacle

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
    each padded by its own ``pad_m`` (the pair's two estimates' uncertainty: ``formation.neighbours``)."""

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
        return [self.pad_m if i < world else getattr(ob, "pad_m", 0.0) for i, ob in enumerate(self.obstacles)]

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
