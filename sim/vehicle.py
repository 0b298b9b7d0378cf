"""The simulated vehicle: a body (the AR Drone model or a rigid body) behind an
ArduPilot-Copter-like state machine (modes, arming, take-off, landing, GUIDED
setpoints, the setpoint timeout, ground contact, wind and sensor noise).
:class:`apf_sim.px4.PX4Vehicle` is the same vehicle behaving as PX4.

No sockets and no clock: ``step()`` advances sim time by one fixed physics
step; the MAVLink bridge (sim/bridge.py) owns the socket and the pacing.
Everything is in the world frame ENU and FLU signs; the bridge converts from
MAVLink's NED/FRD through apf_gcs.core.frames. The enums are MAVLink's own
numbers, from pymavlink's tables.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from typing import Any

import numpy as np

from apf_gcs.core.models import onboard
from apf_gcs.core.models.ardrone import ModelParams
from apf_gcs.core.models.simparams import Param, default_params
from apf_gcs.core.models.wind import wind_step
from apf_gcs.mavlink.dialect import ARDUCOPTER_MODES, mavlink

from .bodies import MODELS, make_body
from .guided import Guided


class Mode(enum.IntEnum):
    """The vehicle's modes, by ArduCopter's custom_mode numbers. As PX4 (the
    bridge encodes them on the wire): GUIDED is OFFBOARD, LOITER AUTO.LOITER,
    LAND AUTO.LAND, POSHOLD POSCTL, STABILIZE STABILIZED, ALT_HOLD ALTCTL."""

    STABILIZE = ARDUCOPTER_MODES["STABILIZE"]
    ALT_HOLD = ARDUCOPTER_MODES["ALT_HOLD"]
    GUIDED = ARDUCOPTER_MODES["GUIDED"]
    LOITER = ARDUCOPTER_MODES["LOITER"]
    LAND = ARDUCOPTER_MODES["LAND"]
    RTL = ARDUCOPTER_MODES["RTL"]
    POSHOLD = ARDUCOPTER_MODES["POSHOLD"]
    BRAKE = ARDUCOPTER_MODES["BRAKE"]


ARMABLE = {Mode.STABILIZE, Mode.ALT_HOLD, Mode.GUIDED, Mode.LOITER, Mode.POSHOLD}
NEEDS_POSITION = {Mode.GUIDED, Mode.LOITER, Mode.POSHOLD, Mode.BRAKE}  # ArduCopter: no arming without an EKF position


class Status(enum.IntEnum):
    """MAV_STATE values, for HEARTBEAT.system_status."""

    UNINIT = mavlink.MAV_STATE_UNINIT
    BOOT = mavlink.MAV_STATE_BOOT
    STANDBY = mavlink.MAV_STATE_STANDBY
    ACTIVE = mavlink.MAV_STATE_ACTIVE
    CRITICAL = mavlink.MAV_STATE_CRITICAL


class Result(enum.IntEnum):
    """MAV_RESULT values, for COMMAND_ACK."""

    ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
    TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    DENIED = mavlink.MAV_RESULT_DENIED
    UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
    FAILED = mavlink.MAV_RESULT_FAILED


class Landed(enum.IntEnum):
    """MAV_LANDED_STATE values."""

    ON_GROUND = mavlink.MAV_LANDED_STATE_ON_GROUND
    IN_AIR = mavlink.MAV_LANDED_STATE_IN_AIR
    TAKEOFF = mavlink.MAV_LANDED_STATE_TAKEOFF
    LANDING = mavlink.MAV_LANDED_STATE_LANDING


def _finite(*xs: float) -> bool:
    return all(isinstance(x, (int, float)) and math.isfinite(x) for x in xs)


class Reports:
    """What the vehicle reports of itself (its boot, checks and estimator; its body's state, with the
    sensor noise its parameters ask for): the part of it that the telemetry reads."""

    t_s: float
    armed_s: float
    trajectory: Any
    body: Any
    rng: np.random.Generator
    armed: bool
    _cmd: np.ndarray

    def p(self, name: str) -> float:
        raise NotImplementedError

    @property
    def booting(self) -> bool:
        return self.t_s < self.p("SIM_BOOT_S") and self.trajectory is None

    @property
    def prearm_ok(self) -> bool:
        return self.t_s >= self.p("SIM_BOOT_S") + self.p("SIM_PREARM_S") or self.trajectory is not None

    extnav: Any = None  # sim/extnav.py: the estimator's external position (SIM_GPS_ENABLE 0)

    @property
    def ekf_ok(self) -> bool:
        """The estimator has a position: LOCAL_POSITION_NED flows, position modes arm. Without GPS, only
        from a fresh external position."""
        if self.trajectory is not None:
            return True
        if self.extnav is not None and self.extnav.enabled and not self.extnav.fresh(self.t_s):
            return False
        return self.t_s >= self.p("SIM_BOOT_S") + self.p("SIM_EKF_S")

    @property
    def system_status(self) -> Status:
        if self.booting:
            return Status.BOOT
        return Status.ACTIVE if self.armed else Status.STANDBY

    @property
    def position_enu_m(self) -> tuple[float, float, float]:
        return self.body.position_enu_m

    @property
    def velocity_enu_m_s(self) -> tuple[float, float, float]:
        carried = getattr(self, "carried_velocity_enu_m_s", None)  # on a moving deck (sim/ship.py)
        return carried if carried is not None else self.body.velocity_enu_m_s

    @property
    def yaw_enu_rad(self) -> float:
        return self.body.yaw_enu_rad

    @property
    def yaw_rate_enu_rad_s(self) -> float:
        return float(self._cmd[0, 2] * self.body.yaw_rate_per_cmd)

    @property
    def tilt_flu_rad(self) -> tuple[float, float]:
        """(roll_left, pitch_forward) in rad."""
        return self.body.tilt_flu_rad

    @property
    def commands(self) -> tuple[float, float, float, float]:
        return tuple(self._cmd[0].tolist())

    @property
    def battery_pct(self) -> float:
        """The charge left: drained over SIM_BATT_DRAIN_S of armed time (0: never)."""
        drain = self.p("SIM_BATT_DRAIN_S")
        return 100.0 if drain <= 0 else max(0.0, 100.0 * (1.0 - self.armed_s / drain))

    def noisy_position_enu_m(self) -> tuple[float, float, float]:
        if self.extnav is not None and self.extnav.enabled and self.extnav.sample is not None:
            return self.extnav.estimate(self.t_s, self.velocity_enu_m_s)  # what the companion said, dead-reckoned
        sd = self.p("SIM_POS_NOISE")
        pos = self.position_enu_m
        return pos if sd == 0 else tuple((np.asarray(pos) + self.rng.normal(0.0, sd, 3)).tolist())

    def attitude_noise_rad(self) -> float:
        sd = self.p("SIM_ATT_NOISE")
        return 0.0 if sd == 0 else float(self.rng.normal(0.0, sd))


class Vehicle(Reports):
    """One simulated copter, as ArduCopter behaves (ArduCopter SITL 4.7, observed). Commands return
    (Result, reason)."""

    autopilot = "ardupilot"
    INITIAL_MODE = Mode.STABILIZE
    READY_TEXT = "ArduPilot Ready"

    def __init__(self, dt_s: float = 0.01, seed: int = 0, params: dict[str, Param] | None = None,
                 model_params: ModelParams = ModelParams(), model: str = "ardrone") -> None:
        self.dt_s = dt_s
        if model not in MODELS:
            raise ValueError(f"model must be one of {', '.join(MODELS)}, got {model!r}")
        self.body = make_body(model, dt_s, model_params)  # what flies: the AR Drone model or a rigid body
        self.params = params or self.default_params()
        if model == "rigid-body":  # ArduCopter's climb speeds, which scale its thrust-as-climb-rate (read-only)
            up, down = self.body.climb_up_per_cmd * 100.0, self.body.climb_down_per_cmd * 100.0
            self.params.setdefault("WPNAV_SPEED_UP", Param(up, up, up, "climb rate of a full thrust, cm/s"))
            self.params.setdefault("WPNAV_SPEED_DN", Param(down, down, down, "descent rate of zero thrust, cm/s"))
        self.rng = np.random.default_rng(seed)
        self.t_s = 0.0
        self.mode = self.INITIAL_MODE
        self._mode_before = self.mode  # the mode before the last change
        self._booted = False
        self._armed_at_s = 0.0
        self.armed = False
        self.landed = Landed.ON_GROUND
        self._cmd = np.zeros((1, 4))
        self._gust = np.zeros(3)
        self.guided = Guided()  # the controller: what it is doing and with what
        self.home_enu_m = (0.0, 0.0, 0.0)
        self.armed_s = 0.0  # of armed time, in all (the battery drains over it)
        self._ground_since_s = 0.0
        self.counters = {"setpoints": 0, "setpoint_timeouts": 0, "ignored_not_guided": 0, "arm_refusals": 0,
                         "offboard_failsafes": 0, "mode_reverts": 0}
        self._stream_rx_s: deque[float] = deque(maxlen=3)  # when the newest setpoints came
        self.trajectory = None  # a mission the vehicle flies by itself (a moving-target stand-in)
        self.carried_velocity_enu_m_s: tuple[float, float, float] | None = None  # by a ship's deck
        self._roll_gain_rad = self.body.roll_rad_per_cmd  # rad of tilt per unit command
        self._pitch_gain_rad = self.body.pitch_rad_per_cmd
        self._gains = onboard.GAINS

    @staticmethod
    def default_params() -> dict[str, Param]:
        return default_params()

    def p(self, name: str) -> float:
        return self.params[name].value

    def gains(self) -> onboard.Gains:
        """The autopilot's gains, rebuilt only when WPNAV_SPEED changes."""
        if self._gains.max_speed_m_s != self.p("WPNAV_SPEED") / 100.0:  # cm/s, as ArduCopter's
            self._gains = onboard.Gains(max_speed_m_s=self.p("WPNAV_SPEED") / 100.0)
        return self._gains

    def fly_trajectory(self, trajectory) -> None:
        """Fly ``trajectory`` (an apf_gcs.core.mission.Trajectory) on sim time, armed and
        in the air from the start, ignoring setpoints: a stand-in for a moving
        target such as a ground robot or a mobile landing pad."""
        self.trajectory = trajectory
        self.body.reset(trajectory.at(0.0)[0], self.yaw_enu_rad)
        self.mode, self.armed = Mode.GUIDED, True
        self.landed = Landed.IN_AIR if trajectory.at(0.0)[0][2] > 0 else Landed.ON_GROUND

    # --- commands ------------------------------------------------------------
    def arm(self, arm: bool, force: bool = False) -> tuple[Result, str]:
        if arm:
            if self.armed:
                return Result.ACCEPTED, "already armed"
            refusal = self._arm_refusal()
            if refusal:
                self.counters["arm_refusals"] += 1
                return refusal
            self.armed = True
            self._ground_since_s = self._armed_at_s = self.t_s
            self.home_enu_m = self.position_enu_m  # ArduPilot's home: where it armed
            self._on_armed()
            self._hold_here()
            return Result.ACCEPTED, "armed"
        if not self.armed:
            return Result.ACCEPTED, "already disarmed"
        if self.landed != Landed.ON_GROUND and not force:
            return Result.DENIED, "Disarm: vehicle is flying (force with param2 = 21196)"
        self.armed = False
        return Result.ACCEPTED, "disarmed"

    def _on_armed(self) -> None:
        """What arming starts besides the motors (PX4: its spool-up)."""

    def _arm_refusal(self) -> tuple[Result, str] | None:
        if self.mode not in ARMABLE:
            return Result.DENIED, f"Arm: Mode not armable ({self.mode.name})"
        if self.booting or not self.prearm_ok:
            return Result.FAILED, "PreArm: waiting for the checks to pass"
        if self.mode in NEEDS_POSITION and not self.ekf_ok:
            return Result.FAILED, "Arm: Need Position Estimate"
        return None

    def set_mode(self, custom_mode: int | None) -> tuple[Result, str]:
        """An ArduCopter custom mode (a PX4 bridge decodes PX4's); None: a mode this
        autopilot does not have."""
        mode = self._mode_of(custom_mode)
        if mode is None:
            return Result.DENIED, f"Mode {custom_mode} not supported"
        return self._enter_mode(mode)

    @staticmethod
    def _mode_of(custom_mode: int | None) -> Mode | None:
        try:
            return Mode(custom_mode) if custom_mode is not None else None
        except ValueError:
            return None

    def _enter_mode(self, mode: Mode) -> tuple[Result, str]:
        if mode != self.mode:
            self._mode_before = self.mode
            self.mode = mode
            self._hold_here()
            if mode == Mode.LAND:
                self.guided.land()
            elif mode == Mode.RTL:
                x, y, z = self.position_enu_m
                self.guided.rtl((self.home_enu_m[0], self.home_enu_m[1], max(z, self.p("RTL_ALT_M"))))
        return Result.ACCEPTED, f"mode {mode.name}"

    def takeoff(self, alt_m: float) -> tuple[Result, str]:
        """ArduCopter's MAV_CMD_NAV_TAKEOFF: FAILED (not DENIED) outside GUIDED, disarmed,
        in the air, or to an altitude not above the current one, as observed."""
        if not _finite(alt_m) or not 0.1 <= alt_m <= 100.0:
            return Result.DENIED, f"Takeoff: altitude {alt_m!r} out of range 0.1..100 m"
        if self.mode != Mode.GUIDED:
            return Result.FAILED, f"Takeoff: mode {self.mode.name} has no user takeoff"
        if not self.armed:
            return Result.FAILED, "Takeoff: not armed"
        if self.landed != Landed.ON_GROUND:
            return Result.FAILED, "Takeoff: already flying"
        if alt_m <= self.position_enu_m[2]:
            return Result.FAILED, "Takeoff: altitude not above the current one"
        x, y, _ = self.position_enu_m
        self.guided.takeoff((x, y, alt_m))
        self.landed = Landed.TAKEOFF
        return Result.ACCEPTED, "taking off"

    def land(self) -> tuple[Result, str]:
        return self.set_mode(Mode.LAND)

    def _guided_setpoint(self, on_ground_ok: bool = False) -> bool:
        """Is a setpoint obeyed now (GUIDED, armed, in the air or ``on_ground_ok``)? Counted."""
        if self.trajectory is not None:
            self.counters["ignored_not_guided"] += 1
            return False
        if self.mode != Mode.GUIDED or not self.armed or (self.landed == Landed.ON_GROUND and not on_ground_ok):
            self.counters["ignored_not_guided"] += 1
            return False
        self.counters["setpoints"] += 1
        return True

    def velocity_setpoint(self, v_enu_m_s, yaw_enu_rad: float | None, yaw_rate_enu_rad_s: float | None) -> bool:
        """ENU m/s, and a heading or a counter-clockwise rate (neither: hold yaw)."""
        if not self._guided_setpoint():
            return False
        target = yaw_enu_rad if yaw_enu_rad is not None else (None if yaw_rate_enu_rad_s is not None
                                                               else self.yaw_enu_rad)
        self.guided.velocity(self.t_s, v_enu_m_s, target, yaw_rate_enu_rad_s or 0.0)
        return True

    def position_setpoint(self, p_enu_m, yaw_enu_rad: float | None) -> bool:
        if not self._guided_setpoint():
            return False
        self.guided.position(self.t_s, p_enu_m, self.yaw_enu_rad if yaw_enu_rad is None else yaw_enu_rad)
        return True

    def attitude_setpoint(self, roll_left_rad: float, pitch_fwd_rad: float, yaw_enu_rad: float | None,
                          yaw_rate_enu_rad_s: float | None, thrust: float) -> bool:
        """Tilt (FLU rad), a heading to hold and/or a feed-forward yaw rate, and
        SET_ATTITUDE_TARGET's thrust: ArduPilot reads it as a climb rate (0.5 holds)."""
        if not self._guided_setpoint():
            return False
        self.guided.attitude(self.t_s, roll_left_rad / self._roll_gain_rad, pitch_fwd_rad / self._pitch_gain_rad,
                             2.0 * thrust - 1.0, yaw_enu_rad, yaw_rate_enu_rad_s or 0.0)
        return True

    def _hold_here(self) -> None:
        self.guided.hold(self.position_enu_m, self.yaw_enu_rad)

    # --- physics ---------------------------------------------------------------
    def _setpoint_timeout(self) -> None:
        """ArduPilot's GUID_TIMEOUT: without a setpoint that long, stop and hover."""
        if self.mode == Mode.GUIDED and self.guided.streamed:
            if self.t_s - self.guided.sp_time_s > self.p("GUID_TIMEOUT"):
                self.counters["setpoint_timeouts"] += 1
                self._hold_here()

    def pilot_climb_m_s(self) -> float:
        """ArduCopter's LOITER and POSHOLD: the throttle stick's climb rate, none within THR_DZ (100) of
        mid-stick, PILOT_SPEED_UP at either end. With no pilot, SITL's stick rests at 1000: they descend
        and land ("SIM Hit ground at 2.5 m/s"), so apf-gcs holds in BRAKE."""
        stick = (self.p("SIM_RC_THR") - 1500.0) / 500.0  # -1..1
        dead = 0.2
        if abs(stick) <= dead:
            return 0.0
        return self.p("PILOT_SPD_M_S") * (stick - math.copysign(dead, stick)) / (1.0 - dead)

    def climb_command(self, climb: float) -> float:
        """The vertical command of an attitude setpoint (ArduPilot: the thrust's climb rate as given)."""
        return climb

    def _controller(self) -> tuple[float, float, float, float]:
        """The four commands for this step, from the mode and the setpoint."""
        if self.trajectory is not None:
            # feed-forward of the path's velocity plus a pull toward its point
            pos, vel = self.trajectory.at(self.t_s)
            pull = onboard.toward_position(pos, self.position_enu_m, self.gains())
            return self.guided.fly_velocity(self, (vel[0] + pull[0], vel[1] + pull[1], vel[2] + pull[2]), 0.0)
        self._setpoint_timeout()
        if self.mode in (Mode.LOITER, Mode.POSHOLD) and self.landed != Landed.ON_GROUND:
            x, y, z = self.guided.hold_enu_m  # the pilot's stick moves the altitude held
            self.guided.hold_enu_m = (x, y, max(-1.0, z + self.pilot_climb_m_s() * self.dt_s))
        return self.guided.commands(self, self.guided.kind if self.mode in (Mode.GUIDED, Mode.LAND, Mode.RTL)
                                    else "hold")

    def _wind(self) -> np.ndarray | None:
        wind, self._gust = wind_step(self._gust, self.p("SIM_WIND_SPD"), self.p("SIM_WIND_DIR"),
                                     self.p("SIM_WIND_GUST"), self.dt_s, self.rng)
        return wind

    def _autopilot_events(self) -> str | None:
        """The end of boot (ArduCopter: a mode set during BOOT does not survive it); returns a
        STATUSTEXT to send, if any."""
        if not self._booted and not self.booting:
            self._booted = True
            if self.mode != self.INITIAL_MODE:
                self.counters["mode_reverts"] += 1
                self.mode = self.INITIAL_MODE
                self._hold_here()
            return self.READY_TEXT
        return None

    def step(self) -> str | None:
        """Advance sim time by dt_s; returns a STATUSTEXT the vehicle announces, if any."""
        self.t_s += self.dt_s
        if self.armed:
            self.armed_s += self.dt_s
        text = self._autopilot_events()
        if self.extnav is not None:
            text = self.extnav.check() or text
        self._physics()
        return text

    def _takeoff_gate(self, climb: float) -> float:
        """The climb command allowed on the ground (PX4: after its spool-up, through its ramp)."""
        return climb

    def _disarmed_on_ground(self) -> None:
        """The auto-disarm on the ground has just happened."""

    def _physics(self) -> None:
        if not self.armed:
            self._cmd[:] = 0.0
            if self.landed != Landed.ON_GROUND:
                # motors off in the air (a forced disarm): the AR Drone model has
                # no free fall, so it descends at the model's full rate.
                self._cmd[0, 3] = -1.0
                self._advance(self._wind())
            return
        on_ground = self.landed == Landed.ON_GROUND
        self._cmd[0] = self._controller()
        if on_ground and self._cmd[0, 3] > 0.0:
            self._cmd[0, 3] = self._takeoff_gate(self._cmd[0, 3])
        if on_ground and self._cmd[0, 3] <= 0.0 and self.trajectory is None:
            # armed and idle on the ground: nothing moves
            self._cmd[:] = 0.0
            delay = self.p("LAND_DISARM_S") if self.mode in (Mode.LAND, Mode.RTL) else self.p("DISARM_DELAY")
            if self.t_s - self._ground_since_s >= delay:
                self.armed = False
                self._disarmed_on_ground()
            return
        self._advance(self._wind())

    def _advance(self, wind) -> None:
        self.body.step(self._cmd, wind)
        z = self.body.z_m
        if z <= 0.0 and self.landed != Landed.ON_GROUND and self._cmd[0, 3] <= 0.0:
            self._touch_down()
        elif z > 0.05 and self.landed == Landed.ON_GROUND:
            self.landed = Landed.IN_AIR
        elif self.landed == Landed.TAKEOFF and z >= self.guided.hold_enu_m[2] - 0.1:
            self.landed = Landed.IN_AIR
        elif self.mode == Mode.LAND and self.landed == Landed.IN_AIR:
            self.landed = Landed.LANDING

    def _touch_down(self) -> None:
        self.landed = Landed.ON_GROUND
        self._ground_since_s = self.t_s
        self.body.rest()  # at rest on the ground: no speed, no tilt
        self._hold_here()
        self.guided.reset_integral()
        if self.mode == Mode.LAND:
            self.guided.land()

