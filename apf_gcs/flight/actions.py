"""What the flight machine asks its adapter to do (the outbox), and how a flight ended.

Setpoints carry MAVLink's frames (NED, FRD) exactly as the message will: the
machine converts from the world frame ENU through ``core.frames`` before it
leaves them here.
"""

from __future__ import annotations

from dataclasses import dataclass

from apf_gcs.core.errors import ApfError
from apf_gcs.core.frames import Vec3

# the setpoint sent, as the message carries it (MAVLink's frames: NED, FRD): velocity output
# fills the first four, attitude output the last five (NaN where a mode has no such field)
SETPOINT_COLUMNS = ("sp_vn_m_s", "sp_ve_m_s", "sp_vd_m_s", "sp_yaw_rate_frd_rad_s",
                    "sp_roll_frd_rad", "sp_pitch_frd_rad", "sp_yaw_ned_rad", "sp_thrust")


@dataclass(frozen=True, slots=True)
class SendCommand:
    name: str
    command: int
    params: tuple[float, ...]
    confirmation: int  # 0 for the first send, then 1, 2, ...


@dataclass(frozen=True, slots=True)
class SendVelocity:
    time_boot_ms: int
    velocity_ned_m_s: Vec3
    yaw_rate_ned_rad_s: float


@dataclass(frozen=True, slots=True)
class SendAttitude:
    time_boot_ms: int
    q_wxyz: tuple[float, float, float, float]
    body_yaw_rate_rad_s: float  # FRD, clockwise positive
    thrust: float


@dataclass(frozen=True, slots=True)
class SendHeartbeat:
    pass


@dataclass(frozen=True, slots=True)
class SendParamRead:
    name: str  # PARAM_REQUEST_READ by name; the answer is a PARAM_VALUE


@dataclass(frozen=True, slots=True)
class SendParamSet:
    name: str  # PARAM_SET by name (a float); the vehicle answers with the PARAM_VALUE it now holds
    value: float


@dataclass(frozen=True, slots=True)
class LogRow:
    values: list[float]  # LOG_COLUMNS, vehicle_time_ms, then SETPOINT_COLUMNS
    rx_mono_s: float  # when the position that made it arrived


@dataclass(frozen=True, slots=True)
class Say:
    text: str  # one line for the user
    warning: bool = False  # warnings are shown even with --quiet


Action = SendCommand | SendVelocity | SendAttitude | SendHeartbeat | SendParamRead | SendParamSet | LogRow | Say
SETPOINTS = (SendVelocity, SendAttitude)


@dataclass(frozen=True)
class Outcome:
    reason: str  # "mission complete", "interrupted", "target lost", "link lost", ...
    error: ApfError | None  # what ended it, if it was not a plain completion

    @property
    def exit_code(self) -> int:
        return 0 if self.error is None else self.error.exit_code
