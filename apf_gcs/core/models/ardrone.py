"""The identified AR Drone 2.0 model the paper flew (shared/notes/ardrone-model.md).

Six linear transfer functions from the AR Drone Simulink Development Kit,
each discretised exactly with a zero-order hold at a fixed step:

====================  ==========================================================
pitch cmd -> theta    (2.513866 s + 4.866058) / (s^2 + 3.978376 s + 11.918399)
theta -> fwd speed    6.154321 / (s + 0.665041)
roll cmd -> phi       (1.483381 s + 3.523642) / (s^2 + 4.2683 s + 12.686511)
phi -> left speed     4.773678 / (s + 0.459552)
yaw cmd -> psi        1.265268 / (s + yaw_pole)   (yaw_pole: see ModelParams)
vertical cmd -> w     (0.152649 s + 5.152912) / (s + 5.81998); height = int w
====================  ==========================================================

Sign convention (stated once, pinned by tests): the model's tilt angles are
the law's FLU ones. A positive pitch angle tilts the drone to fly forward and
a positive roll angle to fly left (the kit's negative pitch-to-speed gain is
folded into the angle's sign). Yaw is ENU, counter-clockwise from east.

The nine linear states, one block per channel, are
``[th1, th2, u_fwd, ph1, ph2, v_left, psi, w1, z]``. Horizontal position is
the only nonlinear part: the body speeds are rotated into ENU by the yaw and
integrated with the trapezoid rule. The model is batched: every array has a
leading axis of N independent vehicles, so one step advances a whole sweep.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

N_LIN = 9
TH1, TH2, U, PH1, PH2, V, PSI, W1, Z = range(N_LIN)
ROLL, PITCH, YAW_RATE, VERTICAL = range(4)


@dataclass(frozen=True, slots=True)
class ModelParams:
    """Coefficients of the identified model.

    yaw_pole_rad_s: the kit's yaw pole is 0.005879 rad/s, an identification
        artefact that pulls the yaw angle back to zero with a 170 s time
        constant. We use a pure integrator (0.0) by default; pass 0.005879 to
        be faithful to the kit.
    ground: if true, the vehicle cannot go below z = 0 (ground contact).
    """

    pitch_num: tuple[float, float] = (2.513866, 4.866058)
    pitch_den: tuple[float, float] = (3.978376, 11.918399)
    pitch_to_speed: tuple[float, float] = (6.154321, 0.665041)
    roll_num: tuple[float, float] = (1.483381, 3.523642)
    roll_den: tuple[float, float] = (4.2683, 12.686511)
    roll_to_speed: tuple[float, float] = (4.773678, 0.459552)
    yaw_gain: float = 1.265268
    yaw_pole_rad_s: float = 0.0
    vert_num: tuple[float, float] = (0.152649, 5.152912)
    vert_pole: float = 5.81998
    ground: bool = True


def continuous_matrices(p: ModelParams) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C_w, D_w): x' = A x + B u, and the climb rate w = C_w x + D_w u."""
    a = np.zeros((N_LIN, N_LIN))
    b = np.zeros((N_LIN, 4))

    def tilt_block(i1: int, i2: int, i_speed: int, num, den, to_speed, cmd: int) -> None:
        # controllable canonical form of (b1 s + b0)/(s^2 + a1 s + a0)
        b1, b0 = num
        a1, a0 = den
        k, pole = to_speed
        a[i1, i2] = 1.0
        a[i2, i1], a[i2, i2] = -a0, -a1
        b[i2, cmd] = 1.0
        # speed' = -pole speed + k * angle, angle = b0 x1 + b1 x2
        a[i_speed, i1], a[i_speed, i2], a[i_speed, i_speed] = k * b0, k * b1, -pole

    tilt_block(TH1, TH2, U, p.pitch_num, p.pitch_den, p.pitch_to_speed, PITCH)
    tilt_block(PH1, PH2, V, p.roll_num, p.roll_den, p.roll_to_speed, ROLL)
    a[PSI, PSI] = -p.yaw_pole_rad_s
    b[PSI, YAW_RATE] = p.yaw_gain
    # w = (b1 s + b0)/(s + a) c:  x' = -a x + c,  w = (b0 - b1 a) x + b1 c
    vb1, vb0 = p.vert_num
    a[W1, W1] = -p.vert_pole
    b[W1, VERTICAL] = 1.0
    c_w = np.zeros(N_LIN)
    c_w[W1] = vb0 - vb1 * p.vert_pole
    d_w = np.zeros(4)
    d_w[VERTICAL] = vb1
    a[Z] = c_w  # z' = w
    b[Z] = d_w
    return a, b, c_w, d_w


def angle_outputs(p: ModelParams) -> tuple[np.ndarray, np.ndarray]:
    """Row vectors that read pitch and roll angles (rad, FLU) off the state."""
    c_th = np.zeros(N_LIN)
    c_th[TH1], c_th[TH2] = p.pitch_num[1], p.pitch_num[0]
    c_ph = np.zeros(N_LIN)
    c_ph[PH1], c_ph[PH2] = p.roll_num[1], p.roll_num[0]
    return c_th, c_ph


def zoh(a: np.ndarray, b: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The exact zero-order-hold discretisation (Ad, Bd): the exponential of [[A, B], [0, 0]] dt is
    [[Ad, Bd], [0, I]] (what scipy.signal's ``cont2discrete`` does for "zoh"; scipy.linalg alone is a quarter
    of the import: every apf-sim starts sooner)."""
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = a, b
    e = expm(block * dt_s)
    return e[:n, :n], e[:n, n:]


@dataclass(frozen=True, slots=True)
class ModelState:
    """N vehicles. lin: (N, 9) linear states; xy_enu_m: (N, 2) east, north;
    vxy_enu_m_s: (N, 2) horizontal world velocity; w_m_s: (N,) climb rate."""

    lin: np.ndarray
    xy_enu_m: np.ndarray
    vxy_enu_m_s: np.ndarray
    w_m_s: np.ndarray

    @property
    def n(self) -> int:
        return self.lin.shape[0]

    @property
    def position_enu_m(self) -> np.ndarray:
        return np.column_stack((self.xy_enu_m, self.lin[:, Z]))

    @property
    def velocity_enu_m_s(self) -> np.ndarray:
        return np.column_stack((self.vxy_enu_m_s, self.w_m_s))

    @property
    def yaw_enu_rad(self) -> np.ndarray:
        return self.lin[:, PSI]



def _clamp_to_ground(state: ModelState) -> ModelState:
    """Ground contact: a vehicle below z = 0 stops at z = 0, loses its
    downward climb state and its downward speed."""
    below = state.lin[:, Z] < 0.0
    if not below.any():
        return state
    lin = state.lin.copy()
    lin[below, Z] = 0.0
    lin[below, W1] = np.maximum(lin[below, W1], 0.0)
    w = np.where(below, np.maximum(state.w_m_s, 0.0), state.w_m_s)
    return ModelState(lin, state.xy_enu_m, state.vxy_enu_m_s, w)


class ArDroneModel:
    """The discretised model at a fixed step ``dt_s``; ``step`` is pure.

    ``step(state, commands, wind)`` advances every vehicle by one step with the
    commands (N, 4) held (roll, pitch, yaw_rate, vertical; FLU signs, each
    clipped to [-1, 1]) and an optional wind (N, 3) or (3,) ENU m/s added to
    the ground velocity.
    """

    def __init__(self, dt_s: float = 0.01, params: ModelParams = ModelParams()) -> None:
        if not (dt_s > 0 and np.isfinite(dt_s)):
            raise ValueError(f"dt_s must be a finite number > 0, got {dt_s!r}")
        self.dt_s = float(dt_s)
        self.params = params
        a, b, self._c_w, self._d_w = continuous_matrices(params)
        ad, bd = zoh(a, b, self.dt_s)
        self._adT, self._bdT = ad.T.copy(), bd.T.copy()
        self._c_th, self._c_ph = angle_outputs(params)
        self._stack_cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def initial(self, n: int = 1, position_enu_m=(0.0, 0.0, 0.0), yaw_enu_rad: float = 0.0) -> ModelState:
        lin = np.zeros((n, N_LIN))
        lin[:, Z] = position_enu_m[2]
        lin[:, PSI] = yaw_enu_rad
        xy = np.tile(np.asarray(position_enu_m[:2], dtype=float), (n, 1))
        return ModelState(lin, xy, np.zeros((n, 2)), np.zeros(n))

    def step(self, state: ModelState, commands: np.ndarray, wind_enu_m_s: np.ndarray | None = None) -> ModelState:
        """One step of dt_s with the commands held."""
        return self.advance(state, commands, 1, wind_enu_m_s)

    def advance(
        self, state: ModelState, commands: np.ndarray, n_steps: int, wind_enu_m_s: np.ndarray | None = None
    ) -> ModelState:
        """``n_steps`` steps with the commands held, as one stacked product.

        The linear states after 1..n steps are x0 Ad^j + u sum(Ad^i) Bd, so
        all n are computed at once; the trapezoid then integrates the rotated
        body speeds. The result equals n calls of ``step`` to rounding. With
        ground contact on, a period in which any vehicle would go below z = 0
        is redone step by step, stopping that vehicle at the ground.
        """
        u = np.clip(commands, -1.0, 1.0)
        wind = None if wind_enu_m_s is None else np.broadcast_to(np.asarray(wind_enu_m_s, dtype=float), (state.n, 3))
        nxt, min_z = self._advance_free(state, u, n_steps, wind)
        if not self.params.ground or min_z >= 0.0:
            return nxt
        if n_steps == 1:
            return _clamp_to_ground(nxt)
        nxt = state
        for _ in range(n_steps):
            nxt = _clamp_to_ground(self._advance_free(nxt, u, 1, wind)[0])
        return nxt

    def _advance_free(
        self, state: ModelState, u: np.ndarray, n_steps: int, wind: np.ndarray | None
    ) -> tuple[ModelState, float]:
        """No ground: the state after n_steps, and the lowest z on the way."""
        n_veh = state.n
        powers, gains = self._stacked(n_steps)
        lin_all = (state.lin @ powers + u @ gains).reshape(n_veh, n_steps, N_LIN)
        w_all = lin_all @ self._c_w + (u @ self._d_w)[:, None]
        yaw = lin_all[:, :, PSI]
        c, s = np.cos(yaw), np.sin(yaw)
        f, l = lin_all[:, :, U], lin_all[:, :, V]
        vx, vy = c * f - s * l, s * f + c * l
        if wind is not None:
            vx, vy = vx + wind[:, :1], vy + wind[:, 1:2]
            w_all = w_all + wind[:, 2:3]
            lin_all[:, :, Z] += wind[:, 2:3] * self.dt_s * np.arange(1, n_steps + 1)
        half = 0.5 * self.dt_s
        x = state.xy_enu_m[:, 0] + half * (state.vxy_enu_m_s[:, 0] + 2.0 * vx[:, :-1].sum(axis=1) + vx[:, -1])
        y = state.xy_enu_m[:, 1] + half * (state.vxy_enu_m_s[:, 1] + 2.0 * vy[:, :-1].sum(axis=1) + vy[:, -1])
        nxt = ModelState(
            lin_all[:, -1].copy(), np.column_stack((x, y)), np.column_stack((vx[:, -1], vy[:, -1])), w_all[:, -1].copy()
        )
        return nxt, float(lin_all[:, :, Z].min())

    def _stacked(self, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
        cached = self._stack_cache.get(n_steps)
        if cached is None:
            powers, gains = [], []
            p = np.eye(N_LIN)
            g = np.zeros((4, N_LIN))
            for _ in range(n_steps):
                g = g @ self._adT + self._bdT  # sum_{i<j} Bd Ad^i in row form
                p = p @ self._adT
                powers.append(p)
                gains.append(g)
            cached = (np.hstack(powers), np.hstack(gains))
            self._stack_cache[n_steps] = cached
        return cached

    def pitch_roll_flu_rad(self, state: ModelState) -> tuple[np.ndarray, np.ndarray]:
        """The tilt angles (N,), FLU signs: pitch > 0 flies forward, roll > 0 left."""
        return state.lin @ self._c_th, state.lin @ self._c_ph
