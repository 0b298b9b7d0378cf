"""The simulated vehicle behaving as PX4 (v1.16 SIH, as observed; ../shared/px4-sitl/README.md),
and the bridge that presents it as PX4 on the wire. Everything that differs from
ArduCopter lives here, as subclasses of the ArduCopter-like :class:`Vehicle` and
:class:`Bridge`:

* start-up: UNINIT, then STANDBY (its timings), AUTO.LOITER at boot;
* modes: OFFBOARD is ACKed but has no effect unless setpoints stream (> 2 Hz), and a
  mode that does not exist is ACKed and ignored; HEARTBEAT.custom_mode packs the
  main and sub mode (``dialect.px4_custom_mode``);
* the offboard-loss failsafe: COM_OF_LOSS_T without a setpoint -> POSCTL,
  MAV_STATE_CRITICAL, "Failsafe activated";
* arming: refused before the health checks pass, and in OFFBOARD without a stream;
* no NAV_TAKEOFF: it climbs on offboard setpoints after a spool-up and a ramp;
* SET_ATTITUDE_TARGET's thrust is collective thrust about a hover of 0.5;
* after a landing's auto-disarm, the HEARTBEAT reads OFFBOARD again with UNINIT;
* ESTIMATOR_STATUS instead of EKF_STATUS_REPORT, ODOMETRY of its estimate with the estimator's reset
  counter (SIM_EKF_RESETS), and a fixed HEARTBEAT rate.
"""

from __future__ import annotations

import math

from apf_gcs.core.models.simparams import PX4_TIMINGS, Param, default_params
from apf_gcs.mavlink.dialect import mavlink, px4_custom_mode, px4_main_sub, px4_unpack

from .bridge import Bridge
from .vehicle import Mode, Result, Status, Vehicle

HOVER_THRUST = 0.5  # PX4 SIH's hover thrust, as observed
# the vehicle's modes as PX4 names them (pymavlink's px4_map)
PX4_NAMES = {Mode.GUIDED: "OFFBOARD", Mode.LOITER: "LOITER", Mode.LAND: "LAND", Mode.POSHOLD: "POSCTL",
             Mode.STABILIZE: "STABILIZED", Mode.ALT_HOLD: "ALTCTL", Mode.RTL: "RTL"}
PX4_MAIN_SUB = {mode: px4_main_sub(name) for mode, name in PX4_NAMES.items()}
PX4_BY_MAIN_SUB = {v: k for k, v in PX4_MAIN_SUB.items()}


class PX4Vehicle(Vehicle):
    """One simulated copter, as PX4 behaves."""

    autopilot = "px4"
    INITIAL_MODE = Mode.LOITER
    READY_TEXT = "Ready for takeoff!"

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.failsafe = False  # the offboard-loss failsafe is active
        self._relanded = False  # after a landing's auto-disarm
        self._vz_thrust = 0.0  # collective thrust: the climb rate it has built up, m/s
        self._thrust = HOVER_THRUST

    @staticmethod
    def default_params() -> dict[str, Param]:
        params = default_params()
        for name, value in PX4_TIMINGS.items():
            params[name].value = value
        return params

    @property
    def system_status(self) -> Status:
        if self.booting:
            return Status.UNINIT
        if self.failsafe:
            return Status.CRITICAL
        if self._relanded and not self.armed:
            return Status.UNINIT
        return super().system_status

    def streaming(self) -> bool:
        """Are offboard setpoints arriving faster than 2 Hz?"""
        return len(self._stream_rx_s) == self._stream_rx_s.maxlen and self.t_s - self._stream_rx_s[0] <= 1.0

    def _on_armed(self) -> None:
        self._vz_thrust = 0.0

    def _arm_refusal(self) -> tuple[Result, str] | None:
        if not self.prearm_ok or self.booting:
            return Result.DENIED, "Arming denied: Resolve system health failures first"
        if self.mode == Mode.GUIDED and not self.streaming():
            return Result.DENIED, "Arming denied: offboard signal lost"
        return None

    def set_mode(self, custom_mode: int | None) -> tuple[Result, str]:
        """The mode (the bridge decoded PX4's main and sub mode into ours); None: one that
        does not exist, which PX4 1.16 ACKs and ignores."""
        mode = self._mode_of(custom_mode)
        if mode is None:
            return Result.ACCEPTED, "unknown mode: ignored"
        if mode == Mode.GUIDED and not self.streaming():
            return Result.ACCEPTED, "offboard: no setpoints, mode unchanged"  # ACKed, no effect
        if mode != self.mode:
            self.failsafe = False
        return self._enter_mode(mode)

    def takeoff(self, alt_m: float) -> tuple[Result, str]:
        return Result.UNSUPPORTED, "Takeoff: climb with offboard setpoints"

    def _guided_setpoint(self, on_ground_ok: bool = False) -> bool:
        if self.trajectory is None:
            self._stream_rx_s.append(self.t_s)  # PX4 counts the stream in any mode
        return super()._guided_setpoint(on_ground_ok=self.armed)  # it takes off on offboard setpoints

    def attitude_setpoint(self, roll_left_rad: float, pitch_fwd_rad: float, yaw_enu_rad: float | None,
                          yaw_rate_enu_rad_s: float | None, thrust: float) -> bool:
        """PX4's SET_ATTITUDE_TARGET: thrust is normalised collective thrust (HOVER_THRUST hovers);
        more accelerates the climb, less the descent."""
        if not super().attitude_setpoint(roll_left_rad, pitch_fwd_rad, yaw_enu_rad, yaw_rate_enu_rad_s, 0.5):
            return False
        self._thrust = thrust
        return True

    def pilot_climb_m_s(self) -> float:
        """AUTO.LOITER holds its altitude whatever the sticks (and POSCTL here has none)."""
        return 0.0

    def climb_command(self, climb: float) -> float:
        accel = 9.81 * (self._thrust / HOVER_THRUST - 1.0) - 0.5 * self._vz_thrust
        climb_max = self.gains().climb_per_vertical_m_s
        self._vz_thrust = max(-climb_max, min(climb_max, self._vz_thrust + accel * self.dt_s))
        return self._vz_thrust / climb_max

    def _setpoint_timeout(self) -> None:
        """No GUID_TIMEOUT: PX4's offboard loss is a failsafe (``_autopilot_events``)."""

    def _autopilot_events(self) -> str | None:
        if not self._booted and not self.booting:
            self._booted = True
            return self.READY_TEXT
        if self.mode == Mode.GUIDED and self.armed and not self.failsafe:
            last = self._stream_rx_s[-1] if self._stream_rx_s else -math.inf
            if self.t_s - last > self.p("COM_OF_LOSS_T"):
                self.counters["offboard_failsafes"] += 1
                self.mode = Mode.POSHOLD
                self._hold_here()
                self.failsafe = True
                return "Failsafe activated: offboard signal lost"
        return None

    def _takeoff_gate(self, climb: float) -> float:
        """The spool-up (COM_SPOOLUP_TIME), then the take-off ramp (MPC_TKO_RAMP_T)."""
        since = self.t_s - self._armed_at_s - self.p("SIM_SPOOLUP_S")
        ramp = self.p("SIM_TKO_RAMP_S")
        return climb * (0.0 if since < 0 else (min(1.0, since / ramp) if ramp > 0 else 1.0))

    def _disarmed_on_ground(self) -> None:
        if self.mode == Mode.LAND:  # as PX4 1.16: OFFBOARD again, UNINIT
            self.mode, self._relanded = self._mode_before, True


class PX4Bridge(Bridge):
    """The bridge of a PX4 vehicle: PX4's mode encoding, autopilot id and estimator message."""

    AUTOPILOT_ID = mavlink.MAV_AUTOPILOT_PX4
    ESTIMATOR_MESSAGE = "ESTIMATOR_STATUS"

    def decode_mode(self, p2: float, p3: float) -> int | None:
        """DO_SET_MODE's main and sub mode (params 2, 3)."""
        mode = PX4_BY_MAIN_SUB.get((int(p2), int(p3)))
        return int(mode) if mode is not None else None

    def decode_custom_mode(self, custom_mode: int) -> int | None:
        return self.decode_mode(*px4_unpack(custom_mode))

    def custom_mode(self) -> int:
        return px4_custom_mode(*PX4_MAIN_SUB[self.vehicle.mode])

    def set_interval(self, msgid: float, interval_us: float) -> tuple[Result, str]:
        if self._msg_name(msgid) == "HEARTBEAT":
            return Result.FAILED, ""  # PX4's heartbeat rate is fixed
        return super().set_interval(msgid, interval_us)
