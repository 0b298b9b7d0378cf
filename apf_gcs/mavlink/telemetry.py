"""What the vehicle tells us, as plain frozen dataclasses in SI units.

``link.decode`` turns pymavlink messages into these; the flight state machine
(``flight.py``) reads nothing else, so it can be driven in tests without a
socket or pymavlink message objects. Positions and velocities stay in NED as
the message has them; ``frames`` converts them to the world frame (ENU).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from apf_gcs.core.frames import Vec3


@dataclass(frozen=True, slots=True)
class Heartbeat:
    mav_type: int
    autopilot: int
    custom_mode: int
    armed: bool
    system_status: int  # MAV_STATE
    signed: bool = False  # the frame carried a MAVLink 2 signature (checked or not)


@dataclass(frozen=True, slots=True)
class SysStatus:
    prearm_ok: bool  # MAV_SYS_STATUS_PREARM_CHECK set in onboard_control_sensors_health
    battery_pct: float = -1.0  # battery_remaining, 0..100 (-1: not reported)
    battery_v: float = math.nan  # voltage_battery, V (NaN: not reported)


@dataclass(frozen=True, slots=True)
class Battery:
    """BATTERY_STATUS, reduced to the charge left."""

    remaining_pct: float  # 0..100 (-1: not reported)


@dataclass(frozen=True, slots=True)
class EstimatorStatus:
    """EKF_STATUS_REPORT (ArduPilot) or ESTIMATOR_STATUS (PX4), reduced to: does the estimator have an
    absolute horizontal position, and how accurate does it say it is?"""

    position_ok: bool
    # ESTIMATOR_STATUS.pos_horiz_accuracy, m, as sent (None: not sent; EKF_STATUS_REPORT's variance is a
    # test ratio, not metres)
    horiz_accuracy_m: float | None = None


@dataclass(frozen=True, slots=True)
class LocalPosition:
    time_boot_ms: int
    position_ned_m: Vec3
    velocity_ned_m_s: Vec3


@dataclass(frozen=True, slots=True)
class Attitude:
    time_boot_ms: int
    yaw_ned_rad: float
    roll_rad: float  # (Z-Y-X Euler angles of body FRD in NED, as MAVLink's ATTITUDE gives them)
    pitch_rad: float


@dataclass(frozen=True, slots=True)
class LandedState:
    landed_state: int  # MAV_LANDED_STATE


@dataclass(frozen=True, slots=True)
class StatusText:
    severity: int
    text: str


@dataclass(frozen=True, slots=True)
class FenceStatus:
    """FENCE_STATUS: the autopilot's own fence."""

    breached: bool
    breach_count: int
    breach_type: int  # FENCE_BREACH


@dataclass(frozen=True, slots=True)
class CommandAck:
    command: int
    result: int  # MAV_RESULT


@dataclass(frozen=True, slots=True)
class HomePosition:
    lat_deg: float
    lon_deg: float
    alt_m: float  # MSL
    local_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # home in the vehicle's local frame (x, y, z)


@dataclass(frozen=True, slots=True)
class ParamValue:
    name: str
    value: float  # as it came: PX4 sends an integer parameter's bits in the float (bytewise encoding)
    param_type: int = 9  # MAV_PARAM_TYPE (9: REAL32)

    def value_of(self, autopilot: int | None) -> float:
        """The parameter's value: PX4's integer parameters are their float's bits read as an integer
        (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE); ArduPilot casts them to the float."""
        if autopilot != 12 or self.param_type not in _INT_FORMATS:  # 12: MAV_AUTOPILOT_PX4
            return self.value
        fmt = _INT_FORMATS[self.param_type]
        return float(struct.unpack(fmt, struct.pack("<f", self.value)[: struct.calcsize(fmt)])[0])


# MAV_PARAM_TYPE's integer types and how their bytes read (little-endian, in the float's four bytes)
_INT_FORMATS = {1: "<B", 2: "<b", 3: "<H", 4: "<h", 5: "<I", 6: "<i"}


@dataclass(frozen=True, slots=True)
class EstimatorResets:
    """PX4's ODOMETRY of its own estimator: ``reset_counter`` steps (mod 256) at each reset of the estimate
    (its position, velocity or attitude: EKF2 sums its reset counts)."""

    count: int


@dataclass(frozen=True, slots=True)
class AutopilotVersion:
    flight_sw_version: int  # major<<24 | minor<<16 | patch<<8 | FIRMWARE_VERSION_TYPE


Event = (Heartbeat | SysStatus | Battery | EstimatorStatus | LocalPosition | Attitude | LandedState | StatusText
         | FenceStatus | CommandAck | HomePosition | ParamValue | AutopilotVersion | EstimatorResets)
