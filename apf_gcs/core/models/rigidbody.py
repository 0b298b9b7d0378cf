"""A rigid-body multirotor: the paper's eqs. 1-10 with an attitude controller,
for testing the multirotor output stage without SITL.

The paper models the quadcopter as a 6-DoF rigid body (section 2): linear
motion from thrust along the body's z axis, gravity and a linear drag
F_D = -k_d v (eqs. 2-5), and Euler's rotational equations
I w' + w x (I w) = tau with a diagonal inertia (eqs. 6-10). It then flew the
AR Drone's identified model instead; this is the rigid body itself, with what
a real autopilot puts in front of it:

* an attitude controller: a PD on the tilt error and a P on the yaw-rate
  error give the torques (a real one shapes the motors' thrusts to the same
  end; the mixer and the motors are lumped into a first-order lag of
  ``motor_tc_s`` on thrust and torques);
* a climb-rate controller that sets the collective thrust, corrected for the
  tilt (thrust as ArduPilot reads SET_ATTITUDE_TARGET.thrust in GUIDED: a
  climb-rate demand).

Frames: the world is ENU, the body FLU. The attitude is Z-Y-X Euler angles
(yaw psi about z up, counter-clockwise from east; pitch theta about the body's
y (left): positive pitches the nose down and flies forward; roll phi about x
(forward): positive lowers the right side and flies right). The world-from-
body rotation is Rz(psi) Ry(theta) Rx(phi), the same rotation as the paper's
eq. 1 written in these axes. The demands come in the law's tilt convention
(roll_left = -phi, pitch_forward = theta), as the AR Drone model's do.

Parameters are those of a 1.5 kg, 450 mm quadrotor (an F450-class frame with
a 4S battery): mass 1.5 kg, inertia Ixx = Iyy = 0.029 and Izz = 0.055 kg m^2,
linear drag 0.3 N s/m (a 3 m/s wind pushes with 0.9 N), thrust up to 2.5
times the weight, a 30 ms motor lag. Integrated with semi-implicit Euler at a
fifth of the model step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

G_M_S2 = 9.80665


@dataclass(frozen=True, slots=True)
class RigidBodyParams:
    mass_kg: float = 1.5
    ixx_kg_m2: float = 0.029
    iyy_kg_m2: float = 0.029
    izz_kg_m2: float = 0.055
    drag_n_s_m: float = 0.3  # k_d of eq. 5
    thrust_max_weights: float = 2.5
    motor_tc_s: float = 0.03
    k_att_1_s2: float = 80.0  # attitude PD: natural frequency ~9 rad/s,
    k_rate_1_s: float = 14.0  # damping ~0.8
    k_yaw_rate_1_s: float = 10.0
    k_climb_1_s: float = 4.0  # climb-rate error -> vertical acceleration,
    k_climb_i_1_s2: float = 4.0  # and its integral (the drag of a steady climb)
    tilt_max_rad: float = math.radians(35.0)
    climb_max_m_s: float = 2.5
    ground: bool = True


@dataclass(frozen=True, slots=True)
class RigidState:
    """One vehicle: position and velocity (ENU), Euler angles (phi, theta, psi),
    body rates (FLU, rad/s), and the motors' present thrust (N) and torques (N m)."""

    position_enu_m: tuple[float, float, float]
    velocity_enu_m_s: tuple[float, float, float]
    euler_rad: tuple[float, float, float]
    rates_flu_rad_s: tuple[float, float, float]
    thrust_n: float
    torque_n_m: tuple[float, float, float]
    climb_integral_m_s2: float = 0.0  # the climb controller's integral, as an acceleration

    @property
    def yaw_enu_rad(self) -> float:
        return self.euler_rad[2]

    @property
    def tilt_flu_rad(self) -> tuple[float, float]:
        """(roll_left, pitch_forward), the law's signs."""
        return -self.euler_rad[0], self.euler_rad[1]


@dataclass(frozen=True, slots=True)
class Demand:
    """What the autopilot is asked for: a tilt (the law's signs), a yaw rate
    (ENU, counter-clockwise) and a climb rate (m/s, up)."""

    roll_left_rad: float
    pitch_forward_rad: float
    yaw_rate_rad_s: float
    climb_m_s: float


class RigidBodyModel:
    """Eqs. 1-10 with an attitude and climb controller; ``step`` is pure."""

    SUBSTEPS = 5

    def __init__(self, dt_s: float = 0.01, params: RigidBodyParams = RigidBodyParams()) -> None:
        if not (dt_s > 0 and math.isfinite(dt_s)):
            raise ValueError(f"dt_s must be a finite number > 0, got {dt_s!r}")
        self.dt_s, self.p = float(dt_s), params

    def initial(self, position_enu_m=(0.0, 0.0, 0.0), yaw_enu_rad: float = 0.0) -> RigidState:
        hover = self.p.mass_kg * G_M_S2 if position_enu_m[2] > 0 else 0.0
        x, y, z = (float(c) for c in position_enu_m)
        return RigidState((x, y, z), (0.0, 0.0, 0.0), (0.0, 0.0, yaw_enu_rad),
                          (0.0, 0.0, 0.0), hover, (0.0, 0.0, 0.0))

    def step(self, s: RigidState, d: Demand, wind_enu_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
             ) -> RigidState:
        """One model step with the demand held."""
        p, h = self.p, self.dt_s / self.SUBSTEPS
        (x, y, z), (vx, vy, vz) = s.position_enu_m, s.velocity_enu_m_s
        (phi, th, psi), (wx, wy, wz) = s.euler_rad, s.rates_flu_rad_s
        thrust, (tx, ty, tz), climb_i = s.thrust_n, s.torque_n_m, s.climb_integral_m_s2
        lim = p.tilt_max_rad
        phi_d = max(-lim, min(lim, -d.roll_left_rad))
        th_d = max(-lim, min(lim, d.pitch_forward_rad))
        climb_d = max(-p.climb_max_m_s, min(p.climb_max_m_s, d.climb_m_s))
        t_max = p.thrust_max_weights * p.mass_kg * G_M_S2
        k_motor = h / (p.motor_tc_s + h)
        for _ in range(self.SUBSTEPS):
            # the controllers: torques and thrust wanted now
            want_tx = p.ixx_kg_m2 * (p.k_att_1_s2 * (phi_d - phi) - p.k_rate_1_s * wx)
            want_ty = p.iyy_kg_m2 * (p.k_att_1_s2 * (th_d - th) - p.k_rate_1_s * wy)
            want_tz = p.izz_kg_m2 * p.k_yaw_rate_1_s * (d.yaw_rate_rad_s - wz)
            tilt = max(0.3, math.cos(phi) * math.cos(th))
            climb_i = max(-G_M_S2 / 2, min(G_M_S2 / 2, climb_i + h * p.k_climb_i_1_s2 * (climb_d - vz)))
            want_t = p.mass_kg * (G_M_S2 + p.k_climb_1_s * (climb_d - vz) + climb_i) / tilt
            want_t = max(0.0, min(t_max, want_t))
            # the motors: a first-order lag
            thrust += k_motor * (want_t - thrust)
            tx, ty, tz = tx + k_motor * (want_tx - tx), ty + k_motor * (want_ty - ty), tz + k_motor * (want_tz - tz)
            # Euler's equations (eqs. 6-9): I w' = tau - w x (I w)
            ix, iy, iz = p.ixx_kg_m2, p.iyy_kg_m2, p.izz_kg_m2
            wx += h * (tx - (iz - iy) * wy * wz) / ix
            wy += h * (ty - (ix - iz) * wz * wx) / iy
            wz += h * (tz - (iy - ix) * wx * wy) / iz
            # Euler-angle kinematics (Z-Y-X)
            sp, cp, ct = math.sin(phi), math.cos(phi), max(1e-3, math.cos(th))
            phi += h * (wx + (wy * sp + wz * cp) * math.tan(th))
            th += h * (wy * cp - wz * sp)
            psi += h * (wy * sp + wz * cp) / ct
            # eq. 2: thrust along the body's z axis (eq. 1's rotation), gravity, drag (eq. 5) against the air
            sph, cph, sth, cth, sps, cps = math.sin(phi), math.cos(phi), math.sin(th), math.cos(th), \
                math.sin(psi), math.cos(psi)
            bz = (cps * sth * cph + sps * sph, sps * sth * cph - cps * sph, cth * cph)  # R @ (0, 0, 1)
            k = p.drag_n_s_m / p.mass_kg
            ax = thrust / p.mass_kg * bz[0] - k * (vx - wind_enu_m_s[0])
            ay = thrust / p.mass_kg * bz[1] - k * (vy - wind_enu_m_s[1])
            az = thrust / p.mass_kg * bz[2] - G_M_S2 - k * (vz - wind_enu_m_s[2])
            vx, vy, vz = vx + h * ax, vy + h * ay, vz + h * az
            x, y, z = x + h * vx, y + h * vy, z + h * vz
            if p.ground and z <= 0.0:  # ground contact: it rests there until the thrust lifts it
                z, vz = 0.0, max(0.0, vz)
                vx, vy, climb_i = 0.0, 0.0, min(climb_i, 0.0)
        return RigidState((x, y, z), (vx, vy, vz), (phi, th, math.remainder(psi, 2 * math.pi)), (wx, wy, wz),
                          thrust, (tx, ty, tz), climb_i)
