"""The simulated vehicle's body: what ``Vehicle`` flies, behind one interface.

* :class:`ArDroneBody` - the paper's identified AR Drone 2.0 model
  (``model.py``): a tilt is a speed (drag dominated), and the onboard velocity
  loop (``autopilot.py``) is written for that.
* :class:`RigidBody` - the 1.5 kg rigid-body multirotor of ``rigidbody.py``
  (the paper's eqs. 1-10 with an attitude and climb controller): a held tilt
  accelerates it, so its velocity loop turns a velocity error into an
  acceleration and that into a tilt through gravity (the multirotor stage of
  ``apf_gcs.airframe``, without feed-forward, run at every physics step as an
  autopilot runs its own).

Both take the vehicle's four normalised commands (roll, pitch, yaw rate,
climb; FLU signs, each in [-1, 1]) and say what a full command stands for
(``roll_rad_per_cmd`` ...), so that the vehicle converts attitude setpoints
and the climb part of ArduPilot's thrust the same way for either.
"""

from __future__ import annotations

import math

import numpy as np

from apf_gcs.core.airframe import MultirotorParams, MultirotorStage
from apf_gcs.core.frames import tilt_mavlink_to_flu, yaw_rate_ned_to_enu

from apf_gcs.core.models import onboard
from apf_gcs.core.models.ardrone import PSI, ArDroneModel, ModelParams
from apf_gcs.core.models.rigidbody import Demand, RigidBodyModel

MODELS = ("ardrone", "rigid-body")


class ArDroneBody:
    """The identified AR Drone model, one vehicle."""

    name = "ardrone"

    def __init__(self, dt_s: float, params: ModelParams = ModelParams()) -> None:
        self.dt_s = dt_s
        self.model = ArDroneModel(dt_s, params)
        self.state = self.model.initial(1)
        mp = self.model.params
        self.roll_rad_per_cmd = mp.roll_num[1] / mp.roll_den[1]  # DC gains: rad of tilt per unit command
        self.pitch_rad_per_cmd = mp.pitch_num[1] / mp.pitch_den[1]
        self.yaw_rate_per_cmd = mp.yaw_gain
        self.climb_up_per_cmd = self.climb_down_per_cmd = onboard.GAINS.climb_per_vertical_m_s

    def reset(self, position_enu_m, yaw_enu_rad: float = 0.0) -> None:
        self.state = self.model.initial(1, position_enu_m, yaw_enu_rad)

    @property
    def position_enu_m(self) -> tuple[float, float, float]:
        return tuple(self.state.position_enu_m[0].tolist())

    @property
    def velocity_enu_m_s(self) -> tuple[float, float, float]:
        return tuple(self.state.velocity_enu_m_s[0].tolist())

    @property
    def yaw_enu_rad(self) -> float:
        return float(self.state.lin[0, PSI])

    @property
    def tilt_flu_rad(self) -> tuple[float, float]:
        """(roll_left, pitch_forward) in rad."""
        th, ph = self.model.pitch_roll_flu_rad(self.state)
        return float(ph[0]), float(th[0])

    @property
    def z_m(self) -> float:
        return float(self.state.lin[0, 8])

    def step(self, cmd: np.ndarray, wind_enu_m_s: np.ndarray | None) -> None:
        self.state = self.model.step(self.state, cmd, wind_enu_m_s)

    def rest(self) -> None:
        """At rest on the ground: no speed, no tilt."""
        st = self.state
        lin = st.lin.copy()
        lin[0, :6] = 0.0
        lin[0, 7] = 0.0
        self.state = type(st)(lin, st.xy_enu_m.copy(), np.zeros((1, 2)), np.zeros(1))

    def velocity_commands(self, v_enu, yaw_rate: float, yaw: float, integral, dt_s: float, g: onboard.Gains):
        ground = (float(self.state.vxy_enu_m_s[0, 0]), float(self.state.vxy_enu_m_s[0, 1]))
        return onboard.velocity_commands(v_enu, yaw_rate, yaw, ground, integral, dt_s, g)


class RigidBody:
    """The rigid-body multirotor, one vehicle. A full tilt command is 30 degrees; a full climb
    command is ArduCopter's WPNAV_SPEED_UP above and WPNAV_SPEED_DN below (its defaults: 2.5 and
    1.5 m/s), which is how ArduPilot reads SET_ATTITUDE_TARGET's thrust."""

    name = "rigid-body"
    TILT_PER_CMD_RAD = math.radians(30.0)

    def __init__(self, dt_s: float, climb_up_m_s: float = 2.5, climb_down_m_s: float = 1.5) -> None:
        self.dt_s = dt_s
        self.model = RigidBodyModel(dt_s)
        self.state = self.model.initial()
        self.roll_rad_per_cmd = self.pitch_rad_per_cmd = self.TILT_PER_CMD_RAD
        self.yaw_rate_per_cmd = onboard.GAINS.yaw_rate_per_cmd_rad_s
        self.climb_up_per_cmd, self.climb_down_per_cmd = climb_up_m_s, climb_down_m_s
        self._loop = self._new_loop()
        self._loop_t = 0.0

    def _new_loop(self) -> MultirotorStage:
        return MultirotorStage(MultirotorParams(feed_forward=False, climb_up_m_s=self.climb_up_per_cmd,
                                                climb_down_m_s=self.climb_down_per_cmd), "climb-rate", self.dt_s)

    def reset(self, position_enu_m, yaw_enu_rad: float = 0.0) -> None:
        self.state = self.model.initial(tuple(float(c) for c in position_enu_m), yaw_enu_rad)
        self._loop = self._new_loop()

    @property
    def position_enu_m(self) -> tuple[float, float, float]:
        return self.state.position_enu_m

    @property
    def velocity_enu_m_s(self) -> tuple[float, float, float]:
        return self.state.velocity_enu_m_s

    @property
    def yaw_enu_rad(self) -> float:
        return self.state.yaw_enu_rad

    @property
    def tilt_flu_rad(self) -> tuple[float, float]:
        return self.state.tilt_flu_rad

    @property
    def z_m(self) -> float:
        return self.state.position_enu_m[2]

    def step(self, cmd: np.ndarray, wind_enu_m_s: np.ndarray | None) -> None:
        roll, pitch, yaw, climb = (float(c) for c in cmd[0])
        per = self.climb_up_per_cmd if climb >= 0 else self.climb_down_per_cmd
        d = Demand(roll * self.roll_rad_per_cmd, pitch * self.pitch_rad_per_cmd, yaw * self.yaw_rate_per_cmd,
                   climb * per)
        wind = (0.0, 0.0, 0.0) if wind_enu_m_s is None else tuple(float(w) for w in wind_enu_m_s)
        self.state = self.model.step(self.state, d, wind)  # type: ignore[arg-type]

    def rest(self) -> None:
        s = self.state
        self.state = self.model.initial((s.position_enu_m[0], s.position_enu_m[1], 0.0), s.yaw_enu_rad)
        self._loop = self._new_loop()

    def velocity_commands(self, v_enu, yaw_rate: float, yaw: float, integral, dt_s: float, g: onboard.Gains):
        """The autopilot's velocity loop for this body: velocity error -> acceleration -> tilt."""
        self._loop_t += dt_s if dt_s > 0 else self.dt_s
        sp = self._loop.step(self._loop_t, tuple(v_enu), self.velocity_enu_m_s, yaw, yaw_rate)
        roll_left, pitch_fwd = tilt_mavlink_to_flu(sp.roll_rad, sp.pitch_rad)
        climb_cmd = 2.0 * (sp.thrust - 0.5)
        cmd = (roll_left / self.roll_rad_per_cmd, pitch_fwd / self.pitch_rad_per_cmd,
               yaw_rate_ned_to_enu(sp.yaw_rate_rad_s) / self.yaw_rate_per_cmd, climb_cmd)
        return tuple(max(-1.0, min(1.0, c)) for c in cmd), integral


def make_body(model: str, dt_s: float, params: ModelParams = ModelParams()):
    if model == "ardrone":
        return ArDroneBody(dt_s, params)
    if model == "rigid-body":
        return RigidBody(dt_s)
    raise ValueError(f"model must be one of {', '.join(MODELS)}, got {model!r}")
