"""Autopilot profiles: what differs between ArduPilot Copter and PX4 when a
companion computer flies them with setpoints.

A profile is data plus a few pure functions; the flight state machine
(``flight.py``) asks it which mode takes setpoints, how to ask for a mode,
how to take off and how to read the HEARTBEAT's ``custom_mode``. Mode numbers
come from pymavlink's own tables (``mode_mapping_acm``, ``px4_map``), never
from numbers written here.

============  =========================  ===========================================
              ArduPilot Copter           PX4 multicopter
============  =========================  ===========================================
autopilot     MAV_AUTOPILOT_ARDUPILOTMEGA  MAV_AUTOPILOT_PX4
tracking      GUIDED (custom_mode 4)      OFFBOARD (main mode 6: custom_mode 6 << 16)
take-off      MAV_CMD_NAV_TAKEOFF         an offboard climb (no NAV_TAKEOFF in OFFBOARD)
hold, land    LOITER, LAND                AUTO.LOITER, AUTO.LAND
before mode   nothing                     setpoints already streaming (> 2 Hz)
setpoint loss GUID_TIMEOUT: it stops      COM_OF_LOSS_T: failsafe, mode POSCTL
============  =========================  ===========================================
"""

from __future__ import annotations

from dataclasses import dataclass

from .dialect import ARDUCOPTER_MODES as ARDUPILOT_MODES
from .dialect import mavlink, mavutil, px4_custom_mode, px4_main_sub, px4_mode_name


@dataclass(frozen=True)
class NavParam:
    """A parameter that external navigation (a position without GPS) needs: its accepted values, or the
    bits that must be set (``bits``)."""

    name: str
    values: tuple[int, ...] = ()
    bits: int = 0
    means: str = ""

    def ok(self, value: float) -> bool:
        v = int(value)
        return (v & self.bits) == self.bits if self.bits else v in self.values

    def wanted(self) -> str:
        return f"{self.name} {self.means}"


@dataclass(frozen=True)
class Profile:
    """How one autopilot family is flown with setpoints."""

    name: str
    autopilot_id: int  # HEARTBEAT.autopilot
    tracking_mode: str  # the mode that takes setpoints
    hold_mode: str
    land_mode: str
    takeoff_by_command: bool  # MAV_CMD_NAV_TAKEOFF, or else an offboard climb
    stream_before_mode: bool  # setpoints must already flow when the mode is asked for
    attitude_thrust: str  # what SET_ATTITUDE_TARGET.thrust means: "climb-rate" or "collective"
    setpoint_timeout_param: str  # the parameter that bounds a setpoint gap
    # what the autopilot does at that timeout: True, a failsafe of its own (PX4's offboard loss: a mode change,
    # which ends the flight); False, it levels the vehicle and holds its height in the same mode (ArduCopter)
    setpoint_timeout_fails_safe: bool
    failsafe_params: tuple[str, ...]  # parameters a pre-flight check shows
    rtl_mode: str = "RTL"
    estimator_message: str = "ESTIMATOR_STATUS"  # what says whether the estimator has a position (PX4's)
    # what carries the estimator's reset counter (PX4's ODOMETRY; ArduPilot's EKF says so in STATUSTEXT)
    reset_message: str | None = "ODOMETRY"
    # the autopilot's own fence: (the parameter that enables it, its radius in m, its ceiling in m); a
    # value of 0 for the radius or the ceiling is "none" on both
    fence_params: tuple[str, str, str] = ("FENCE_ENABLE", "FENCE_RADIUS", "FENCE_ALT_MAX")
    # the horizontal speed limit of velocity setpoints, m/s: PX4's MPC_XY_VEL_MAX holds them to it (a 6 m/s
    # setpoint flew 1.5 m/s with it at 2); ArduCopter's GUIDED has none (with WPNAV_SPEED at 2 m/s, 6 flew 6)
    speed_param: str | None = None
    # the autopilot's own navigation limits, which a flight's speed limit defaults to (flight/stream.py): the
    # horizontal speed, the climb and descent rates, the horizontal acceleration; in the parameters' units,
    # ``limit_scale`` of them a metre (ArduPilot's are cm/s and cm/s^2). ArduCopter's horizontal one is
    # LOIT_SPEED, the fastest it lets a pilot fly under position control (GUIDED's velocity setpoints are
    # capped by neither it nor WPNAV_SPEED, which is AUTO's cruise speed)
    limit_params: tuple[str, str, str, str] = ("", "", "", "")
    limit_scale: float = 1.0
    # what flying on an external position (--vehicle-pose) needs set (docs/indoors.md, docs/params/)
    extnav_params: tuple[NavParam, ...] = ()
    # whether the estimator's origin (SET_GPS_GLOBAL_ORIGIN, --pose-origin) keeps its altitude above the sea.
    # PX4 v1.16's EKF2, its height from vision, resets that height to the vision's as if its origin were at sea
    # level: given the origin's 489.4 m (SIH's home), its estimate jumped 489 m down when the vision came back
    # from a 2 s gap (5 of 5 runs), and given it before any pose it never got ready to arm. Given 0 m, it flew
    # on (5 of 5). Indoors the altitude above the sea is used by nothing; the declination comes from the rest
    origin_altitude: bool = True

    def extnav_missing(self, params: dict) -> list[str] | None:
        """The external-navigation parameters not set as needed ('NAME wanted (now V)'), or None if not all
        were read."""
        if not all(n.name in params for n in self.extnav_params):
            return None
        return [f"{n.wanted()} (now {params[n.name]:g})" for n in self.extnav_params if not n.ok(params[n.name])]

    def autopilot_fence(self, params: dict) -> tuple[bool, float | None, float | None] | None:
        """(enabled, radius m or None, ceiling m or None) from the parameters read, or None if not all came."""
        names = self.fence_params
        if not all(n in params for n in names):
            return None
        enable, radius, ceiling = (params[n] for n in names)
        enabled = bool(enable) if self.autopilot_id != mavlink.MAV_AUTOPILOT_PX4 else enable != 0  # GF_ACTION
        return enabled, (radius if radius > 0 else None), (ceiling if ceiling > 0 else None)

    def speed_limit_m_s(self, params: dict) -> float | None:
        value = params.get(self.speed_param) if self.speed_param is not None else None
        return value if value is not None and value > 0 else None

    def setpoint_timeout_s(self, params: dict) -> float | None:
        """The autopilot's own setpoint timeout (GUID_TIMEOUT, COM_OF_LOSS_T) as read, vehicle s; None unread."""
        value: object = params.get(self.setpoint_timeout_param)
        if isinstance(value, (int, float)) and 0 < value < float("inf"):
            return float(value)
        return None

    def navigation_limits(self, params: dict) -> tuple[float | None, ...]:
        """(horizontal m/s, up m/s, down m/s, accel m/s^2) from the parameters read: None where one was not read
        or is not a positive number."""
        def si(name: str) -> float | None:
            value: object = params.get(name)
            if isinstance(value, (int, float)) and 0 < value < float("inf"):
                return float(value) * self.limit_scale
            return None
        return tuple(si(name) for name in self.limit_params)

    def mode_number(self, name: str) -> int:
        """custom_mode of a mode name."""
        if self.autopilot_id == mavlink.MAV_AUTOPILOT_PX4:
            return px4_custom_mode(*px4_main_sub(name))
        return ARDUPILOT_MODES[name]

    def mode_name(self, custom_mode: int | None) -> str:
        """A HEARTBEAT custom_mode as a mode name (the number itself when unknown)."""
        if custom_mode is None:
            return "-"
        if self.autopilot_id == mavlink.MAV_AUTOPILOT_PX4:
            return px4_mode_name(custom_mode) or str(custom_mode)
        return mavutil.mode_mapping_acm.get(custom_mode, str(custom_mode))

    def set_mode_params(self, name: str) -> tuple[float, ...]:
        """MAV_CMD_DO_SET_MODE's params 1-3 for a mode name."""
        flag = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.autopilot_id == mavlink.MAV_AUTOPILOT_PX4:
            return (flag, *px4_main_sub(name))
        return (flag, ARDUPILOT_MODES[name], 0)


# ArduCopter holds in BRAKE, not LOITER: LOITER flies the pilot's throttle stick as a climb rate, and with
# no pilot (a companion's flight; SITL's stick rests at 1000) it descends at PILOT_SPEED_UP to the ground.
# BRAKE stops and holds position and altitude, sticks ignored; a pilot takes it back with a mode switch.
ARDUPILOT = Profile(
    name="ArduPilot", autopilot_id=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, tracking_mode="GUIDED", hold_mode="BRAKE",
    land_mode="LAND", takeoff_by_command=True, stream_before_mode=False, attitude_thrust="climb-rate",
    setpoint_timeout_param="GUID_TIMEOUT", setpoint_timeout_fails_safe=False,
    failsafe_params=("GUID_TIMEOUT", "FS_GCS_ENABLE", "DISARM_DELAY"),
    estimator_message="EKF_STATUS_REPORT", reset_message=None,
    limit_params=("LOIT_SPEED", "WPNAV_SPEED_UP", "WPNAV_SPEED_DN", "WPNAV_ACCEL"), limit_scale=0.01,
    extnav_params=(NavParam("VISO_TYPE", (1,), means="1 (MAVLink: VISION_POSITION_ESTIMATE)"),
                   NavParam("EK3_SRC1_POSXY", (6,), means="6 (ExternalNav)"),
                   NavParam("EK3_SRC1_VELXY", (0, 6), means="6 (ExternalNav) or 0"),
                   NavParam("EK3_SRC1_POSZ", (1, 6), means="1 (Baro) or 6 (ExternalNav)")),
)
PX4 = Profile(
    name="PX4", autopilot_id=mavlink.MAV_AUTOPILOT_PX4, tracking_mode="OFFBOARD", hold_mode="LOITER",
    land_mode="LAND", takeoff_by_command=False, stream_before_mode=True, attitude_thrust="collective",
    setpoint_timeout_param="COM_OF_LOSS_T", setpoint_timeout_fails_safe=True,
    failsafe_params=("COM_OF_LOSS_T", "COM_OBL_RC_ACT", "NAV_DLL_ACT"),
    fence_params=("GF_ACTION", "GF_MAX_HOR_DIST", "GF_MAX_VER_DIST"), speed_param="MPC_XY_VEL_MAX",
    limit_params=("MPC_XY_VEL_MAX", "MPC_Z_VEL_MAX_UP", "MPC_Z_VEL_MAX_DN", "MPC_ACC_HOR"),
    extnav_params=(NavParam("EKF2_EV_CTRL", bits=3, means="with bits 0 and 1 (horizontal and vertical position)"),
                   NavParam("EKF2_HGT_REF", (1, 3), means="3 (vision) or 1 (baro)")),
    origin_altitude=False,
)
PROFILES = {"ardupilot": ARDUPILOT, "px4": PX4}


def profile_for(autopilot_id: int) -> Profile | None:
    """The profile of a HEARTBEAT.autopilot value, or None for an autopilot we do not fly."""
    return next((p for p in PROFILES.values() if p.autopilot_id == autopilot_id), None)


def autopilot_name(autopilot_id: int) -> str:
    entry = mavlink.enums["MAV_AUTOPILOT"].get(autopilot_id)
    return entry.name if entry is not None else str(autopilot_id)


def version_text(flight_sw_version: int) -> str:
    """AUTOPILOT_VERSION.flight_sw_version (major<<24 | minor<<16 | patch<<8 | type) as text."""
    major, minor, patch, kind = (flight_sw_version >> 24) & 0xFF, (flight_sw_version >> 16) & 0xFF, \
        (flight_sw_version >> 8) & 0xFF, flight_sw_version & 0xFF
    suffix = {0: "-dev", 64: "-alpha", 128: "-beta", 192: "-rc", 255: ""}.get(kind, f"-type{kind}")
    return f"{major}.{minor}.{patch}{suffix}"


# STATUSTEXTs after which an ARM refusal is worth retrying: the vehicle is still getting ready
TEMPORARY_REFUSALS = ("need position estimate", "waiting for", "initialising", "initializing", "not healthy",
                      "ekf", "gps", "ahrs", "prearm", "pre-arm", "resolve system health", "not ready",
                      "home position", "calibrating", "compass")


def is_temporary(text: str) -> bool:
    """True if a vehicle's explanation of a refusal says it is not ready yet."""
    low = text.lower()
    return any(word in low for word in TEMPORARY_REFUSALS)


# STATUSTEXTs that are an autopilot's failsafe (or its own fence) taking the vehicle, and those that
# say one is over ("GCS Failsafe Cleared", PX4's "Failsafe deactivated")
FAILSAFE_WORDS = ("failsafe", "fence breach")
FAILSAFE_OVER = ("clear", "deactivat", "resolved", "recovered", "prearm", "pre-arm")


def is_failsafe(text: str) -> bool:
    """True if a vehicle's STATUSTEXT says one of its failsafes (or its own fence) has acted."""
    low = text.lower()
    return any(word in low for word in FAILSAFE_WORDS) and not any(word in low for word in FAILSAFE_OVER)
