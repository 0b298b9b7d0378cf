"""The preview law: the paper's potential field, closed on the measured
velocity, with the target's acceleration fed forward and, for a mission
target, a look-ahead that anticipates corners. Beyond the paper; ``law.py``
stays the paper's (``--law paper``, the default).

The paper's law (eqs. 11-14) puts the gradient's pull on the target's own
velocity, V_C = V_T + V, and eqs. 17-18 turn V_C into a tilt. Three things
leave error on the table, and this law changes each:

1. **A corner is a velocity step.** At a 90-degree turn the target's
   velocity turns at once, and any vehicle that can only accelerate so hard
   overshoots. A mission target's future is known, so the law tracks a
   *reference* that starts the turn early: the target's path seen through a
   triangular window of half-width h (``lookahead_s``), which looks h ahead
   and h back,

       p_s(t) = integral of w(tau) p_T(t + tau) dtau,   w(tau) = (h - |tau|) / h^2 on [-h, h],
       v_s(t) = (1/h^2) [integral_0^h p_T(t + tau) dtau - integral_-h^0 p_T(t + tau) dtau],
       a_s(t) = (p_T(t + h) - 2 p_T(t) + p_T(t - h)) / h^2,

   the exact first and second derivatives of p_s (a corner's velocity step
   becomes an acceleration of |dV|/h spread over 2h; an altitude step a climb
   spread the same way). The window's average of a curve lies inside it, by
   about (h^2 / 12) a (half the window's variance h^2/6 times the curvature),
   so that much is taken back: p_ref = p_s - (h^2 / 12) a_s.
   An external target (LPS, MAVLink) has no known future: its reference is
   the latest sample, its velocity as sampled, and an acceleration estimated
   from past velocities only (:class:`AccelerationEstimator`).
2. **The reference's acceleration is fed forward.** The potential and V_C
   stay the paper's, on the reference: V = -grad U(p_R - p_ref), saturated at
   V_max (eq. 13), V_C = v_ref + V (eq. 14). Then a velocity loop on the
   measured velocity v asks for the acceleration

       a = a_ref + K_v (V_C - v),

   a second-order error dynamic (with eq. 12's gradient gain 2: natural
   frequency sqrt(2 K_v), damping sqrt(K_v / 8)) instead of the paper's
   first-order lag behind the vehicle's own speed response.
3. **The AR Drone's speed response is inverted, not assumed settled.** Eqs.
   17-18 command the tilt whose *steady* speed is V_C; the identified model's
   speed takes 1.5-2.2 s to get there (dv/dt = G theta - D v per body axis).
   The AR Drone stage of this law asks for the tilt that gives the wanted
   acceleration now, theta = (dv_b/dt + D v_b) / G, in commands
   c = (dv_b/dt + D v_b) / (D S) with S the speed scale of eqs. 17-18
   (3.78, 2.88 m/s) and D the drag pole (0.665, 0.460 1/s). The model's speeds
   are states of the body frame, so a yaw rate r turns them with the body:
   the body acceleration wanted is dv_b/dt = R(psi)^T a - r J v_b
   (J a quarter turn).
   On a multirotor the stage is the velocity loop of ``airframe.py``, fed
   a_ref instead of its derivative of V_C.

Kept from the paper: the potential and its saturation, the dead zone, eq.
14's sum, the heading law (eq. 20 on V_C's course), the vertical command
(eq. 19) and the velocity setpoint (V_C, limited as eqs. 17-18 limit it).

Pure: numbers in, numbers out; the estimator's memory is in its object.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, Protocol

from .argtypes import require_non_negative
from .fence import Fence
from .frames import Vec3, world_enu_to_body_flu
from .law import Commands, LawOutput, LawParams, VehicleScales, _clip1, attraction, commands_of, shaped, track
from .obstacles import Avoidance, ObstacleField
from .kinds import LawName

Chooser = Callable[[Vec3, "Avoidance | None"], Vec3]  # the law's V_C (and the obstacles' part) -> the one flown


class Net(Protocol):
    """A learned policy's safety net (``core.learned.SafetyNet``), as the law calls it: its ``features`` of a
    period (what the policy sees), and its choice (the policy's V_C, or None: the law's own)."""

    features: Callable[[float, Vec3, Vec3, Vec3, Vec3, Vec3 | None], Any]

    def choose(self, t_s: float, x: Any, error_m: float, obstacle: bool) -> Vec3 | None: ...


LAWS = ("paper", "preview")
WINDOW_POINTS = 8  # midpoint-rule points per half window (the integrals above)

PositionAt = Callable[[float], tuple[Vec3, Vec3]]  # time offset (s) -> the target's (position, velocity)


@dataclass(frozen=True, slots=True)
class PreviewParams:
    """lookahead_s: h, the half-width of the window a mission target is seen
        through (0: no look-ahead, the target itself).
    climb_lookahead_s: the same for the vertical axis: an altitude step spread over twice this, which
        an autopilot's shaped climb follows closely (with 0.8 s ArduCopter SITL overshot a 0.5 m step
        by 0.35 m; 1.5 s halved its vertical RMS).
    k_v_1_s: K_v, the gain of the velocity loop of the AR Drone stage, 1/s
        (a multirotor's is the multirotor stage's).
    k_i_1_s2: the integral gain of that loop, 1/s^2: what a steady wind needs (the AR Drone's
        commands set its speed through the air); held within the acceleration of a full pitch
        command (D S).
    accel_tau_s: the time constant of an external target's acceleration
        estimate, s.
    """

    lookahead_s: float = 0.8
    climb_lookahead_s: float = 1.5
    k_v_1_s: float = 4.5
    k_i_1_s2: float = 0.5
    accel_tau_s: float = 0.3

    def __post_init__(self) -> None:
        require_non_negative(self, ("lookahead_s", "climb_lookahead_s", "k_v_1_s", "k_i_1_s2", "accel_tau_s"))
        for name in ("lookahead_s", "climb_lookahead_s"):
            if getattr(self, name) > 10.0:
                raise ValueError(f"{name} must be at most 10 s, got {getattr(self, name)!r}")


@dataclass(frozen=True, slots=True)
class Reference:
    """What the preview law tracks: position, velocity and acceleration, ENU."""

    position_enu_m: Vec3
    velocity_enu_m_s: Vec3
    accel_enu_m_s2: Vec3


def _add(a: Vec3, b: Vec3, k: float = 1.0) -> Vec3:
    return (a[0] + k * b[0], a[1] + k * b[1], a[2] + k * b[2])


def lookahead_reference(at: PositionAt, h_s: float) -> Reference:
    """The reference of a target whose path is known: ``at(dt)`` is its position and velocity
    dt seconds from now (dt in [-h, h]). h = 0: the target itself, with no acceleration."""
    if h_s <= 0.0:
        p, v = at(0.0)
        return Reference(p, v, (0.0, 0.0, 0.0))
    n = WINDOW_POINTS
    ahead = back = smooth = (0.0, 0.0, 0.0)
    weight_sum = 0.0
    for i in range(n):
        tau = (i + 0.5) / n * h_s
        w = 1.0 - tau / h_s
        pa, pb = at(tau)[0], at(-tau)[0]
        ahead, back = _add(ahead, pa), _add(back, pb)
        smooth = _add(smooth, _add(pa, pb), w)
        weight_sum += 2.0 * w
    p_now, p_ahead, p_back = at(0.0)[0], at(h_s)[0], at(-h_s)[0]
    ps = tuple(c / weight_sum for c in smooth)
    vs = tuple((a - b) / (n * h_s) for a, b in zip(ahead, back, strict=True))
    acc = tuple((a - 2.0 * c + b) / (h_s * h_s) for a, c, b in zip(p_ahead, p_now, p_back, strict=True))
    p_ref = _add(ps, acc, -h_s * h_s / 12.0)  # type: ignore[arg-type]
    return Reference(p_ref, vs, acc)  # type: ignore[arg-type]


class AccelerationEstimator:
    """An external target's acceleration from its past velocities: the finite difference of
    consecutive velocities (at their own times), low-passed with time constant tau, and held
    within ``max_m_s2``. A gap longer than ``reset_after_s`` starts it again from zero."""

    def __init__(self, tau_s: float = 0.3, max_m_s2: float = 5.0, reset_after_s: float = 1.0) -> None:
        self.tau_s, self.max_m_s2, self.reset_after_s = tau_s, max_m_s2, reset_after_s
        self._last: tuple[float, Vec3] | None = None
        self.accel_enu_m_s2: Vec3 = (0.0, 0.0, 0.0)

    def add(self, t_s: float, v_enu_m_s: Vec3) -> Vec3:
        last = self._last
        if last is not None and t_s <= last[0]:
            return self.accel_enu_m_s2  # the same sample again: nothing new
        self._last = (t_s, v_enu_m_s)
        if last is None or t_s - last[0] > self.reset_after_s:
            self.accel_enu_m_s2 = (0.0, 0.0, 0.0)
            return self.accel_enu_m_s2
        dt = t_s - last[0]
        k = 1.0 - math.exp(-dt / self.tau_s) if self.tau_s > 0 else 1.0
        raw = tuple((a - b) / dt for a, b in zip(v_enu_m_s, last[1], strict=True))
        a = tuple(f + k * (r - f) for f, r in zip(self.accel_enu_m_s2, raw, strict=True))
        norm = math.sqrt(sum(c * c for c in a))
        if norm > self.max_m_s2:
            a = tuple(c * self.max_m_s2 / norm for c in a)
        self.accel_enu_m_s2 = a  # type: ignore[assignment]
        return self.accel_enu_m_s2


def estimated_reference(position_enu_m: Vec3, velocity_enu_m_s: Vec3, t_s: float,
                        estimator: AccelerationEstimator) -> Reference:
    """The reference of a target known only from its past samples."""
    return Reference(position_enu_m, velocity_enu_m_s, estimator.add(t_s, velocity_enu_m_s))


def ardrone_tilt_commands(accel_enu_m_s2: Vec3, v_enu_m_s: Vec3, yaw_enu_rad: float, yaw_rate_rad_s: float,
                          scales: VehicleScales) -> tuple[float, float]:
    """The AR Drone's (roll, pitch) commands that give the wanted world acceleration now, by
    the identified model's inverse (module docstring, point 3). Each clipped to [-1, 1]."""
    a_f, a_l, _ = world_enu_to_body_flu(accel_enu_m_s2, yaw_enu_rad)
    v_f, v_l, _ = world_enu_to_body_flu(v_enu_m_s, yaw_enu_rad)
    dv_f = a_f + yaw_rate_rad_s * v_l  # dv_b/dt = R^T a - r J v_b, J (x, y) = (-y, x)
    dv_l = a_l - yaw_rate_rad_s * v_f
    pitch = (dv_f + scales.pitch_drag_1_s * v_f) / (scales.pitch_drag_1_s * scales.pitch_speed_m_s)
    roll = (dv_l + scales.roll_drag_1_s * v_l) / (scales.roll_drag_1_s * scales.roll_speed_m_s)
    return _clip1(roll), _clip1(pitch)


class PreviewLaw:
    """The preview law of one flight: its memory is the velocity loop's integral and an
    external target's acceleration estimate."""

    def __init__(self, params: LawParams, preview: PreviewParams, scales: VehicleScales,
                 fence: Fence | None = None, obstacles: ObstacleField | None = None) -> None:
        self.params, self.preview, self.scales, self.fence = params, preview, scales, fence
        self.obstacles = obstacles
        self.estimator = AccelerationEstimator(preview.accel_tau_s)
        self._integral: Vec3 = (0.0, 0.0, 0.0)
        self._last_t: float | None = None

    def known(self, at: PositionAt) -> Reference:
        """A target whose path is known (a mission): looked ahead."""
        pp = self.preview
        ref = lookahead_reference(at, pp.lookahead_s)
        if pp.climb_lookahead_s == pp.lookahead_s:
            return ref
        z = lookahead_reference(at, pp.climb_lookahead_s)  # the vertical axis through its own window
        return Reference((*ref.position_enu_m[:2], z.position_enu_m[2]), (*ref.velocity_enu_m_s[:2],
                         z.velocity_enu_m_s[2]), (*ref.accel_enu_m_s2[:2], z.accel_enu_m_s2[2]))

    def estimated(self, t_s: float, position_enu_m: Vec3, velocity_enu_m_s: Vec3) -> Reference:
        """A target known from its past samples only (LPS, MAVLink)."""
        return estimated_reference(position_enu_m, velocity_enu_m_s, t_s, self.estimator)

    def step(self, t_s: float, drone_enu_m: Vec3, drone_vel_enu_m_s: Vec3, yaw_enu_rad: float,
             ref: Reference, choose: Chooser | None = None) -> LawOutput:
        """One evaluation: the paper law's output (eqs. 15-20 on this V_C), with the AR Drone's roll
        and pitch from the model's inverse and ``accel_ff_enu_m_s2`` the reference's acceleration
        (a multirotor stage's feed-forward). ``choose``: a learned policy's net, which may fly another V_C
        through the same stage."""
        params, scales, fence = self.params, self.scales, self.fence
        v, saturated, in_dead_zone = attraction(drone_enu_m, ref.position_enu_m, params)
        vc = _add(ref.velocity_enu_m_s, v)  # eq. 14 on the reference
        vc, avoidance = shaped(drone_enu_m, vc, ref.position_enu_m, fence, self.obstacles, drone_vel_enu_m_s,
                               t_s=t_s)
        if choose is not None:
            vc = choose(vc, avoidance)
        a_ref = ref.accel_enu_m_s2
        if avoidance is not None:  # nothing fed forward toward a near obstacle either
            a_ref = self.obstacles.limit_accel(drone_enu_m, a_ref)  # type: ignore[union-attr]
        out = commands_of(v, ref.velocity_enu_m_s, vc, yaw_enu_rad, saturated, in_dead_zone, params, scales)
        err = (vc[0] - drone_vel_enu_m_s[0], vc[1] - drone_vel_enu_m_s[1], 0.0)
        dt = t_s - self._last_t if self._last_t is not None else 0.0
        self._last_t = t_s
        if 0.0 < dt <= 1.0:
            self._integral = _limit(_add(self._integral, err, self.preview.k_i_1_s2 * dt),
                                    scales.pitch_drag_1_s * scales.pitch_speed_m_s)
        k = self.preview.k_v_1_s
        accel = _add(_add(a_ref, err, k), self._integral)
        c = out.commands
        roll, pitch = ardrone_tilt_commands(accel, drone_vel_enu_m_s, yaw_enu_rad,
                                            c.yaw_rate * scales.yaw_rate_rad_s, scales)
        return replace(out, commands=Commands(roll, pitch, c.yaw_rate, c.vertical), accel_ff_enu_m_s2=a_ref,
                       avoidance=avoidance)


def _limit(a: Vec3, max_len: float) -> Vec3:
    n = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    return a if n <= max_len else (a[0] * max_len / n, a[1] * max_len / n, a[2] * max_len / n)


class TrackingLaw:
    """Either law for one flight or offline run, on one target sample: the paper's on the target
    (kept inside the fence), or the preview law's on the target's reference, looked ahead with
    ``lookahead`` (a mission: its position and velocity dt from now) or estimated from the samples."""

    def __init__(self, name: str, params: LawParams, preview: PreviewParams, scales: VehicleScales,
                 fence: Fence | None = None, obstacles: ObstacleField | None = None, net: Net | None = None) -> None:
        if name not in LAWS:
            raise ValueError(f"law must be one of {', '.join(LAWS)}, got {name!r}")
        self.name, self.params, self.scales, self.fence = name, params, scales, fence
        self.obstacles = obstacles
        self.net = net  # a learned policy flying, this law its teacher and its net (core.learned)
        self.preview = PreviewLaw(params, preview, scales, fence, obstacles) if name == LawName.PREVIEW else None

    def set_obstacles(self, obstacles: ObstacleField | None) -> None:
        """Other obstacles from now on (a formation's: the other vehicles where they are now)."""
        self.obstacles = obstacles
        if self.preview is not None:
            self.preview.obstacles = obstacles

    def set_fence(self, fence: Fence | None) -> None:
        """Another fence from now on (a landing opens the floor over the pad)."""
        self.fence = fence
        if self.preview is not None:
            self.preview.fence = fence

    def __call__(self, t_s: float, drone_enu_m: Vec3, drone_vel_enu_m_s: Vec3, yaw_enu_rad: float,
                 target_enu_m: Vec3, target_vel_enu_m_s: Vec3,
                 lookahead: PositionAt | None = None) -> tuple[LawOutput, bool]:
        """(the output, whether the target was outside the fence)."""
        fence, p, v, outside = self.fence, target_enu_m, target_vel_enu_m_s, False
        if fence is not None:
            p, v, outside = fence.clamp(p, v)  # tracked at the fence's edge
        if self.preview is None:
            choose = self._chooser(t_s, drone_enu_m, drone_vel_enu_m_s, p, v, None) if self.net else None
            out = track(drone_enu_m, yaw_enu_rad, p, v, self.params, self.scales, fence, self.obstacles,
                        drone_vel_enu_m_s, t_s)
            if choose is not None and (vc := choose(out.v_cmd_enu_m_s, out.avoidance)) is not out.v_cmd_enu_m_s:
                out = replace(commands_of(out.v_grad_enu_m_s, out.v_target_enu_m_s, vc, yaw_enu_rad, out.saturated,
                                          out.in_dead_zone, self.params, self.scales),  # the policy's V_C, eqs. 15-20
                              avoidance=out.avoidance)
        else:
            ref = (self.preview.known(lookahead) if lookahead is not None
                   else self.preview.estimated(t_s, target_enu_m, target_vel_enu_m_s))
            if fence is not None:
                ref = fenced(ref, fence)
            choose = (self._chooser(t_s, drone_enu_m, drone_vel_enu_m_s, ref.position_enu_m, ref.velocity_enu_m_s,
                                    ref.accel_enu_m_s2) if self.net else None)
            out = self.preview.step(t_s, drone_enu_m, drone_vel_enu_m_s, yaw_enu_rad, ref, choose)
        return out, outside

    def _chooser(self, t_s: float, drone: Vec3, drone_v: Vec3, ref: Vec3, ref_v: Vec3,
                 ref_a: Vec3 | None) -> Chooser:
        """The net's choice of this period's V_C, given the law's own (and what the obstacles did to it): the
        policy's (limited by the fence, as the law's is), or the law's. ``ref``: what the law tracks."""
        net = self.net
        assert net is not None
        x = net.features(t_s, drone, drone_v, ref, ref_v, ref_a)
        err = math.dist(drone, ref)

        def choose(law_vc: Vec3, avoidance: Avoidance | None) -> Vec3:
            near = avoidance is not None and any(c != 0.0 for c in (*avoidance.repulsion_enu_m_s,
                                                                    *avoidance.vortex_enu_m_s,
                                                                    *avoidance.filtered_enu_m_s))
            vc = net.choose(t_s, x, err, near)
            if vc is None:
                return law_vc
            return self.fence.limit(drone, vc) if self.fence is not None else vc
        return choose


def fenced(ref: Reference, fence: Fence) -> Reference:
    """The reference kept inside the fence (at its edge, not accelerating, when outside)."""
    p, v, outside = fence.clamp(ref.position_enu_m, ref.velocity_enu_m_s)
    return Reference(p, v, (0.0, 0.0, 0.0) if outside else ref.accel_enu_m_s2)


def describe(law_name: str, params: LawParams, preview: PreviewParams) -> str:
    """The law and its parameters, for a figure's title."""
    paper = f"V_max {params.v_max_m_s:g} m/s, k_psi {params.k_yaw:g}, k_Vh {params.k_vh:g}"
    if law_name == LawName.PAPER:
        return f"paper law ({paper}, R {params.dead_zone_m:g} m)"
    return f"preview law ({paper}, look-ahead {preview.lookahead_s:g} s, K_v {preview.k_v_1_s:g} 1/s)"
