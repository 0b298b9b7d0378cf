"""The simulated vehicle: the AR Drone model behind an ArduPilot-Copter-like
state machine (modes, arming, take-off, landing, GUIDED setpoints, the
setpoint timeout, ground contact, wind and sensor noise).

No sockets and no clock: ``step()`` advances sim time by one fixed physics
step; the MAVLink bridge (sim/bridge.py) owns the socket and the pacing.
Everything is in the world frame ENU and FLU signs; the bridge converts from
MAVLink's NED/FRD through apf_gcs.frames.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from . import autopilot as onboard
from .bodies import MODELS, make_body
from .model import ModelParams
from .wind import wind_step


class Mode(enum.IntEnum):
    """The vehicle's modes, by ArduCopter's custom_mode numbers. As PX4 (the
    bridge encodes them on the wire): GUIDED is OFFBOARD, LOITER AUTO.LOITER,
    LAND AUTO.LAND, POSHOLD POSCTL, STABILIZE STABILIZED, ALT_HOLD ALTCTL."""

    STABILIZE = 0
    ALT_HOLD = 2
    GUIDED = 4
    LOITER = 5
    LAND = 9
    POSHOLD = 16
    BRAKE = 17


ARMABLE = {Mode.STABILIZE, Mode.ALT_HOLD, Mode.GUIDED, Mode.LOITER, Mode.POSHOLD}
NEEDS_POSITION = {Mode.GUIDED, Mode.LOITER, Mode.POSHOLD, Mode.BRAKE}  # ArduCopter: no arming without an EKF position
AUTOPILOTS = ("ardupilot", "px4")


class Status(enum.IntEnum):
    """MAV_STATE values, for HEARTBEAT.system_status."""

    UNINIT = 0
    BOOT = 1
    STANDBY = 3
    ACTIVE = 4
    CRITICAL = 5


class Result(enum.IntEnum):
    """MAV_RESULT values, for COMMAND_ACK."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4


class Landed(enum.IntEnum):
    """MAV_LANDED_STATE values."""

    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


@dataclass
class Param:
    value: float
    lo: float
    hi: float
    doc: str


def default_params() -> dict[str, Param]:
    """The simulator's settings, as MAVLink parameters (names <= 16 chars)."""
    return {
        "GUID_TIMEOUT": Param(3.0, 0.1, 60.0, "s without a setpoint before the vehicle stops and hovers"),
        "DISARM_DELAY": Param(10.0, 0.0, 127.0, "s armed on the ground before it disarms itself"),
        "LAND_SPEED": Param(0.5, 0.1, 0.885, "descent rate in LAND, m/s"),
        "LAND_DISARM_S": Param(2.0, 0.0, 30.0, "s after touchdown in LAND before disarming"),
        "WPNAV_SPEED": Param(1.0, 0.1, 3.7, "horizontal speed cap of hold, brake and take-off, m/s"),
        "SIM_WIND_SPD": Param(0.0, 0.0, 10.0, "steady wind speed, m/s"),
        "SIM_WIND_DIR": Param(0.0, 0.0, 360.0, "direction the wind blows from, deg clockwise from north"),
        "SIM_WIND_GUST": Param(0.0, 0.0, 5.0, "gust strength (std of a 2 s Gauss-Markov process), m/s"),
        "SIM_POS_NOISE": Param(0.0, 0.0, 1.0, "position noise std, m"),
        "SIM_ATT_NOISE": Param(0.0, 0.0, 0.2, "attitude noise std, rad"),
        # start-up, as observed on the real autopilots (ArduCopter SITL 4.7, PX4 1.16 SIH)
        "SIM_BOOT_S": Param(1.5, 0.0, 60.0, "s in MAV_STATE_BOOT (ArduPilot; a mode set then reverts) or UNINIT"),
        "SIM_PREARM_S": Param(23.5, 0.0, 300.0, "s after boot until the pre-arm bit is set"),
        "SIM_EKF_S": Param(41.5, 0.0, 300.0, "s after boot until the EKF has a position (LOCAL_POSITION_NED flows)"),
        "COM_OF_LOSS_T": Param(1.0, 0.1, 60.0, "PX4: s without offboard setpoints before the failsafe (POSCTL)"),
        "SIM_SPOOLUP_S": Param(1.0, 0.0, 10.0, "PX4: s after arming before the motors climb (COM_SPOOLUP_TIME)"),
        "SIM_TKO_RAMP_S": Param(3.0, 0.0, 10.0, "PX4: s over which a take-off climb ramps up (MPC_TKO_RAMP_T)"),
    }


HOVER_THRUST = 0.5  # PX4 SIH's hover thrust, as observed
PX4_TIMINGS = {"SIM_BOOT_S": 1.3, "SIM_PREARM_S": 4.4, "SIM_EKF_S": 0.4}


def _finite(*xs: float) -> bool:
    return all(isinstance(x, (int, float)) and math.isfinite(x) for x in xs)


class Vehicle:
    """One simulated copter. Commands return (Result, reason)."""

    def __init__(self, dt_s: float = 0.01, seed: int = 0, params: dict[str, Param] | None = None,
                 model_params: ModelParams = ModelParams(), autopilot: str = "ardupilot", model: str = "ardrone"
                 ) -> None:
        if autopilot not in AUTOPILOTS:
            raise ValueError(f"autopilot must be one of {', '.join(AUTOPILOTS)}, got {autopilot!r}")
        self.autopilot = autopilot
        self.dt_s = dt_s
        if model not in MODELS:
            raise ValueError(f"model must be one of {', '.join(MODELS)}, got {model!r}")
        self.body = make_body(model, dt_s, model_params)  # what flies: the AR Drone model or a rigid body
        self.params = params or default_params()
        if model == "rigid-body":  # ArduCopter's climb speeds, which scale its thrust-as-climb-rate (read-only)
            up, down = self.body.climb_up_per_cmd * 100.0, self.body.climb_down_per_cmd * 100.0
            self.params.setdefault("WPNAV_SPEED_UP", Param(up, up, up, "climb rate of a full thrust, cm/s"))
            self.params.setdefault("WPNAV_SPEED_DN", Param(down, down, down, "descent rate of zero thrust, cm/s"))
        if autopilot == "px4" and params is None:
            for name, value in PX4_TIMINGS.items():
                self.params[name].value = value
        self.rng = np.random.default_rng(seed)
        self.t_s = 0.0
        self.mode = Mode.LOITER if autopilot == "px4" else Mode.STABILIZE
        self.failsafe = False  # PX4's offboard-loss failsafe is active
        self._mode_before = self.mode  # the mode before the last change
        self._relanded = False  # PX4 after a landing's auto-disarm
        self._booted = False
        self._armed_at_s = 0.0
        self._vz_thrust = 0.0  # PX4 collective thrust: the climb rate it has built up, m/s
        self.armed = False
        self.landed = Landed.ON_GROUND
        self._cmd = np.zeros((1, 4))
        self._gust = np.zeros(3)
        # the GUIDED controller: what it is doing and with what
        self._sp_kind = "hold"  # hold | velocity | position | attitude | takeoff | land
        self._sp_time_s = -math.inf
        self._hold_enu_m = (0.0, 0.0, 0.0)
        self._hold_yaw_rad = 0.0
        self._vel_enu = (0.0, 0.0, 0.0)
        self._yaw_target: float | None = None
        self._yaw_rate = 0.0
        self._att = (0.0, 0.0, 0.0)  # roll_cmd, pitch_cmd, vertical_cmd
        self._thrust: float | None = None  # PX4's collective thrust, when that is what came
        self._ground_since_s = 0.0
        self._integral = onboard.NO_INTEGRAL  # the velocity loop's integral (east, north), m
        self.counters = {"setpoints": 0, "setpoint_timeouts": 0, "ignored_not_guided": 0, "arm_refusals": 0,
                         "offboard_failsafes": 0, "mode_reverts": 0}
        self._stream_rx_s: deque[float] = deque(maxlen=3)  # when the newest setpoints came (PX4's stream check)
        self.trajectory = None  # a mission the vehicle flies by itself (a moving-target stand-in)
        self._roll_gain_rad = self.body.roll_rad_per_cmd  # rad of tilt per unit command
        self._pitch_gain_rad = self.body.pitch_rad_per_cmd
        self._gains = onboard.GAINS

    def gains(self) -> onboard.Gains:
        """The autopilot's gains, rebuilt only when WPNAV_SPEED changes."""
        if self._gains.max_speed_m_s != self.p("WPNAV_SPEED"):
            self._gains = onboard.Gains(max_speed_m_s=self.p("WPNAV_SPEED"))
        return self._gains

    def fly_trajectory(self, trajectory) -> None:
        """Fly ``trajectory`` (an apf_gcs.mission.Trajectory) on sim time, armed and
        in the air from the start, ignoring setpoints: a stand-in for a moving
        target such as a ground robot or a mobile landing pad."""
        self.trajectory = trajectory
        self.body.reset(trajectory.at(0.0)[0], self.yaw_enu_rad)
        self.mode, self.armed = Mode.GUIDED, True
        self.landed = Landed.IN_AIR if trajectory.at(0.0)[0][2] > 0 else Landed.ON_GROUND

    # --- what the vehicle reports --------------------------------------------
    def p(self, name: str) -> float:
        return self.params[name].value

    @property
    def px4(self) -> bool:
        return self.autopilot == "px4"

    @property
    def booting(self) -> bool:
        return self.t_s < self.p("SIM_BOOT_S") and self.trajectory is None

    @property
    def prearm_ok(self) -> bool:
        return self.t_s >= self.p("SIM_BOOT_S") + self.p("SIM_PREARM_S") or self.trajectory is not None

    @property
    def ekf_ok(self) -> bool:
        """The estimator has a position: LOCAL_POSITION_NED flows, position modes arm."""
        return self.t_s >= self.p("SIM_BOOT_S") + self.p("SIM_EKF_S") or self.trajectory is not None

    @property
    def system_status(self) -> Status:
        if self.booting:
            return Status.UNINIT if self.px4 else Status.BOOT
        if self.failsafe:
            return Status.CRITICAL
        if self._relanded and not self.armed:
            return Status.UNINIT
        return Status.ACTIVE if self.armed else Status.STANDBY

    def streaming(self) -> bool:
        """PX4: are offboard setpoints arriving faster than 2 Hz?"""
        return len(self._stream_rx_s) == self._stream_rx_s.maxlen and self.t_s - self._stream_rx_s[0] <= 1.0

    @property
    def position_enu_m(self) -> tuple[float, float, float]:
        return self.body.position_enu_m

    @property
    def velocity_enu_m_s(self) -> tuple[float, float, float]:
        return self.body.velocity_enu_m_s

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

    def noisy_position_enu_m(self) -> tuple[float, float, float]:
        sd = self.p("SIM_POS_NOISE")
        pos = self.position_enu_m
        return pos if sd == 0 else tuple((np.asarray(pos) + self.rng.normal(0.0, sd, 3)).tolist())

    def attitude_noise_rad(self) -> float:
        sd = self.p("SIM_ATT_NOISE")
        return 0.0 if sd == 0 else float(self.rng.normal(0.0, sd))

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
            self._vz_thrust = 0.0
            self._hold_here()
            return Result.ACCEPTED, "armed"
        if not self.armed:
            return Result.ACCEPTED, "already disarmed"
        if self.landed != Landed.ON_GROUND and not force:
            return Result.DENIED, "Disarm: vehicle is flying (force with param2 = 21196)"
        self.armed = False
        return Result.ACCEPTED, "disarmed"

    def _arm_refusal(self) -> tuple[Result, str] | None:
        if self.px4:
            if not self.prearm_ok or self.booting:
                return Result.DENIED, "Arming denied: Resolve system health failures first"
            if self.mode == Mode.GUIDED and not self.streaming():
                return Result.DENIED, "Arming denied: offboard signal lost"
            return None
        if self.mode not in ARMABLE:
            return Result.DENIED, f"Arm: Mode not armable ({self.mode.name})"
        if self.booting or not self.prearm_ok:
            return Result.FAILED, "PreArm: waiting for the checks to pass"
        if self.mode in NEEDS_POSITION and not self.ekf_ok:
            return Result.FAILED, "Arm: Need Position Estimate"
        return None

    def set_mode(self, custom_mode: int | None) -> tuple[Result, str]:
        """An ArduCopter custom mode (the bridge decodes PX4's); None: a mode this
        autopilot does not have, which PX4 ACKs and ignores."""
        mode: Mode | None
        try:
            mode = Mode(custom_mode) if custom_mode is not None else None
        except ValueError:
            mode = None
        if mode is None:
            if self.px4:
                return Result.ACCEPTED, "unknown mode: ignored"  # as PX4 1.16 does
            return Result.DENIED, f"Mode {custom_mode} not supported"
        if self.px4 and mode == Mode.GUIDED and not self.streaming():
            return Result.ACCEPTED, "offboard: no setpoints, mode unchanged"  # ACKed, no effect
        if mode != self.mode:
            self.failsafe = False
            self._mode_before = self.mode
            self.mode = mode
            self._hold_here()
            if mode == Mode.LAND:
                self._sp_kind = "land"
        return Result.ACCEPTED, f"mode {mode.name}"

    def takeoff(self, alt_m: float) -> tuple[Result, str]:
        """ArduCopter's MAV_CMD_NAV_TAKEOFF: FAILED (not DENIED) outside GUIDED, disarmed,
        in the air, or to an altitude not above the current one, as observed."""
        if self.px4:
            return Result.UNSUPPORTED, "Takeoff: climb with offboard setpoints"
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
        self._hold_enu_m = (x, y, alt_m)
        self._sp_kind = "takeoff"
        self.landed = Landed.TAKEOFF
        return Result.ACCEPTED, "taking off"

    def land(self) -> tuple[Result, str]:
        return self.set_mode(Mode.LAND)

    def _guided_setpoint(self) -> bool:
        if self.trajectory is not None:
            self.counters["ignored_not_guided"] += 1
            return False
        if self.px4:
            self._stream_rx_s.append(self.t_s)  # PX4 counts the stream in any mode
        on_ground_ok = self.px4 and self.armed  # PX4 takes off on offboard setpoints
        if self.mode != Mode.GUIDED or not self.armed or (self.landed == Landed.ON_GROUND and not on_ground_ok):
            self.counters["ignored_not_guided"] += 1
            return False
        self.counters["setpoints"] += 1
        self._sp_time_s = self.t_s
        return True

    def velocity_setpoint(self, v_enu_m_s, yaw_enu_rad: float | None, yaw_rate_enu_rad_s: float | None) -> bool:
        """ENU m/s, and a heading or a counter-clockwise rate (neither: hold yaw)."""
        if not self._guided_setpoint():
            return False
        self._sp_kind = "velocity"
        self._vel_enu = tuple(v_enu_m_s)
        self._yaw_target = yaw_enu_rad if yaw_enu_rad is not None else (
            None if yaw_rate_enu_rad_s is not None else self.yaw_enu_rad)
        self._yaw_rate = yaw_rate_enu_rad_s or 0.0
        return True

    def position_setpoint(self, p_enu_m, yaw_enu_rad: float | None) -> bool:
        if not self._guided_setpoint():
            return False
        self._sp_kind = "position"
        self._hold_enu_m = tuple(p_enu_m)
        self._hold_yaw_rad = self.yaw_enu_rad if yaw_enu_rad is None else yaw_enu_rad
        return True

    def attitude_setpoint(self, roll_left_rad: float, pitch_fwd_rad: float, yaw_enu_rad: float | None,
                          yaw_rate_enu_rad_s: float | None, climb_cmd: float) -> bool:
        """Tilt (FLU rad), a heading to hold and/or a feed-forward yaw rate,
        and the climb command in [-1, 1] (ArduPilot's thrust-as-climb-rate)."""
        if not self._guided_setpoint():
            return False
        self._sp_kind = "attitude"
        self._att = (roll_left_rad / self._roll_gain_rad, pitch_fwd_rad / self._pitch_gain_rad, climb_cmd)
        self._thrust = None
        self._yaw_target = yaw_enu_rad
        self._yaw_rate = yaw_rate_enu_rad_s or 0.0
        return True

    def collective_thrust_setpoint(self, roll_left_rad: float, pitch_fwd_rad: float, yaw_enu_rad: float | None,
                                   yaw_rate_enu_rad_s: float | None, thrust: float) -> bool:
        """PX4's SET_ATTITUDE_TARGET: thrust is normalised collective thrust (HOVER_THRUST
        hovers); more accelerates the climb, less the descent."""
        if not self.attitude_setpoint(roll_left_rad, pitch_fwd_rad, yaw_enu_rad, yaw_rate_enu_rad_s, 0.0):
            return False
        self._thrust = thrust
        return True

    def _hold_here(self) -> None:
        self._sp_kind = "hold"
        self._hold_enu_m = self.position_enu_m
        self._hold_yaw_rad = self.yaw_enu_rad

    # --- physics ---------------------------------------------------------------
    def _controller(self) -> tuple[float, float, float, float]:
        """The four commands for this step, from the mode and the setpoint."""
        yaw = self.yaw_enu_rad
        g = self.gains()
        if self.trajectory is not None:
            # feed-forward of the path's velocity plus a pull toward its point
            pos, vel = self.trajectory.at(self.t_s)
            pull = onboard.toward_position(pos, self.position_enu_m, g)
            v = (vel[0] + pull[0], vel[1] + pull[1], vel[2] + pull[2])
            return self._fly_velocity(v, 0.0, yaw, g)
        if self.mode == Mode.GUIDED and self._sp_kind in ("velocity", "attitude", "position") and not self.px4:
            if self.t_s - self._sp_time_s > self.p("GUID_TIMEOUT"):
                self.counters["setpoint_timeouts"] += 1
                self._hold_here()  # stop and hover, as ArduPilot does after GUID_TIMEOUT
        kind = self._sp_kind if self.mode in (Mode.GUIDED, Mode.LAND) else "hold"
        if kind == "velocity":
            rate = self._yaw_rate if self._yaw_target is None else onboard.yaw_rate_toward(self._yaw_target, yaw, g)
            return self._fly_velocity(self._vel_enu, rate, yaw, g)
        if kind == "attitude":
            rate = self._yaw_rate
            if self._yaw_target is not None:
                rate += onboard.yaw_rate_toward(self._yaw_target, yaw, g)
            roll, pitch, climb = self._att
            if self._thrust is not None:  # PX4: collective thrust about a hover of HOVER_THRUST
                accel = 9.81 * (self._thrust / HOVER_THRUST - 1.0) - 0.5 * self._vz_thrust
                climb_max = g.climb_per_vertical_m_s
                self._vz_thrust = max(-climb_max, min(climb_max, self._vz_thrust + accel * self.dt_s))
                climb = self._vz_thrust / climb_max
            yaw_cmd = rate / g.yaw_rate_per_cmd_rad_s
            roll, pitch, yaw_cmd, climb = (max(-1.0, min(1.0, c)) for c in (roll, pitch, yaw_cmd, climb))
            return roll, pitch, yaw_cmd, climb
        if kind == "land":
            x, y, _ = self._hold_enu_m
            v = onboard.toward_position((x, y, 0.0), self.position_enu_m, g)
            return self._fly_velocity((v[0], v[1], -self.p("LAND_SPEED")), 0.0, yaw, g)
        # hold, position and take-off: fly to the point and keep the heading
        v = onboard.toward_position(self._hold_enu_m, self.position_enu_m, g)
        return self._fly_velocity(v, onboard.yaw_rate_toward(self._hold_yaw_rad, yaw, g), yaw, g)

    def _fly_velocity(self, v_enu, yaw_rate: float, yaw: float, g) -> tuple[float, float, float, float]:
        cmd, self._integral = self.body.velocity_commands(v_enu, yaw_rate, yaw, self._integral, self.dt_s, g)
        return cmd

    def _wind(self) -> np.ndarray | None:
        wind, self._gust = wind_step(self._gust, self.p("SIM_WIND_SPD"), self.p("SIM_WIND_DIR"),
                                     self.p("SIM_WIND_GUST"), self.dt_s, self.rng)
        return wind

    def _autopilot_events(self) -> str | None:
        """Boot's end and PX4's offboard-loss failsafe; returns a STATUSTEXT to send, if any."""
        if not self._booted and not self.booting:
            self._booted = True
            if not self.px4 and self.mode != Mode.STABILIZE:
                self.counters["mode_reverts"] += 1  # a mode set during BOOT does not survive it
                self.mode = Mode.STABILIZE
                self._hold_here()
            return "ArduPilot Ready" if not self.px4 else "Ready for takeoff!"
        if self.px4 and self.mode == Mode.GUIDED and self.armed and not self.failsafe:
            last = self._stream_rx_s[-1] if self._stream_rx_s else -math.inf
            if self.t_s - last > self.p("COM_OF_LOSS_T"):
                self.counters["offboard_failsafes"] += 1
                self.mode = Mode.POSHOLD
                self._hold_here()
                self.failsafe = True
                return "Failsafe activated: offboard signal lost"
        return None

    def step(self) -> str | None:
        """Advance sim time by dt_s; returns a STATUSTEXT the vehicle announces, if any."""
        self.t_s += self.dt_s
        text = self._autopilot_events()
        self._physics()
        return text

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
        if self.px4 and on_ground and self._cmd[0, 3] > 0.0:  # PX4: spool-up, then a take-off ramp
            since = self.t_s - self._armed_at_s - self.p("SIM_SPOOLUP_S")
            ramp = self.p("SIM_TKO_RAMP_S")
            self._cmd[0, 3] *= 0.0 if since < 0 else (min(1.0, since / ramp) if ramp > 0 else 1.0)
        if on_ground and self._cmd[0, 3] <= 0.0 and self.trajectory is None:
            # armed and idle on the ground: nothing moves
            self._cmd[:] = 0.0
            delay = self.p("LAND_DISARM_S") if self.mode == Mode.LAND else self.p("DISARM_DELAY")
            if self.t_s - self._ground_since_s >= delay:
                self.armed = False
                if self.px4 and self.mode == Mode.LAND:  # as PX4 1.16: OFFBOARD again, UNINIT
                    self.mode, self._relanded = self._mode_before, True
            return
        self._advance(self._wind())

    def _advance(self, wind) -> None:
        self.body.step(self._cmd, wind)
        z = self.body.z_m
        if z <= 0.0 and self.landed != Landed.ON_GROUND and self._cmd[0, 3] <= 0.0:
            self._touch_down()
        elif z > 0.05 and self.landed == Landed.ON_GROUND:
            self.landed = Landed.IN_AIR
        elif self.landed == Landed.TAKEOFF and z >= self._hold_enu_m[2] - 0.1:
            self.landed = Landed.IN_AIR
        elif self.mode == Mode.LAND and self.landed == Landed.IN_AIR:
            self.landed = Landed.LANDING

    def _touch_down(self) -> None:
        self.landed = Landed.ON_GROUND
        self._ground_since_s = self.t_s
        self.body.rest()  # at rest on the ground: no speed, no tilt
        self._hold_here()
        self._integral = onboard.NO_INTEGRAL
        if self.mode == Mode.LAND:
            self._sp_kind = "land"
