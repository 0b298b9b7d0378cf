"""Decoding: pymavlink messages as the telemetry events the flight reads, MAVLink's
integer units into SI (m, m/s, rad, s), NED kept (the callers convert to ENU
through ``core.frames``)."""

from __future__ import annotations

import math

from . import telemetry as tm
from .dialect import mavlink

ARMED_FLAG = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
PREARM_CHECK = mavlink.MAV_SYS_STATUS_PREARM_CHECK
# EKF_STATUS_REPORT: a usable absolute horizontal position, and not the constant-position fallback
EKF_POSITION_OK = mavlink.EKF_POS_HORIZ_ABS
EKF_NO_POSITION = mavlink.EKF_CONST_POS_MODE
# ESTIMATOR_STATUS (PX4)
ESTIMATOR_POSITION_OK = mavlink.ESTIMATOR_POS_HORIZ_ABS
ESTIMATOR_AUTOPILOT = mavlink.MAV_ESTIMATOR_TYPE_AUTOPILOT  # ODOMETRY of the autopilot's own estimate


def signed_frame(msg) -> bool:
    """Did the message come in a MAVLink 2 frame with a signature? (Without a key of ours it is read, its
    signature unchecked: pymavlink's ``get_signed`` then says False.)"""
    buf = getattr(msg, "_msgbuf", None) or b""
    return len(buf) > 2 and buf[0] == mavlink.PROTOCOL_MARKER_V2 and bool(buf[2] & mavlink.MAVLINK_IFLAG_SIGNED)


def local_position(msg) -> tuple[tuple[float, float, float], tuple[float, float, float], float]:
    """LOCAL_POSITION_NED: (position NED m, velocity NED m/s, time s)."""
    return (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz), msg.time_boot_ms / 1000.0


def global_position(msg) -> tuple[float, float, float, tuple[float, float, float], float]:
    """GLOBAL_POSITION_INT: (lat_deg, lon_deg, alt_m MSL, velocity NED m/s, time s)."""
    return (msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0, (msg.vx / 100.0, msg.vy / 100.0, msg.vz / 100.0),
            msg.time_boot_ms / 1000.0)


def follow_target(msg) -> tuple[float, float, float, tuple[float, float, float] | None, float]:
    """FOLLOW_TARGET: (lat_deg, lon_deg, alt_m MSL, velocity NED m/s or None, time s)."""
    has_vel = bool(msg.est_capabilities & 0b10)
    return (msg.lat / 1e7, msg.lon / 1e7, float(msg.alt), tuple(msg.vel) if has_vel else None, msg.timestamp / 1000.0)


def home_position(msg) -> tuple[float, float, float, tuple[float, float, float]]:
    """HOME_POSITION: (lat_deg, lon_deg, alt_m MSL, its local NED position (x, y, z) m; a field that is not
    a finite number is 0: the local frame's origin is then taken to be at home)."""
    local = tuple(float(v) if math.isfinite(v) else 0.0 for v in (msg.x, msg.y, msg.z))
    return msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000.0, local  # type: ignore[return-value]


def decode(msg) -> tm.Event | None:
    """A pymavlink message as a telemetry event (SI units, NED kept), or None for a
    message the flight does not read."""
    kind = msg.get_type()
    if kind == "LOCAL_POSITION_NED":
        p, v, _ = local_position(msg)
        return tm.LocalPosition(msg.time_boot_ms, p, v)
    if kind == "ATTITUDE":
        return tm.Attitude(msg.time_boot_ms, msg.yaw, msg.roll, msg.pitch)
    if kind == "HEARTBEAT":
        return tm.Heartbeat(msg.type, msg.autopilot, msg.custom_mode, bool(msg.base_mode & ARMED_FLAG),
                            msg.system_status, signed_frame(msg))
    if kind == "SYS_STATUS":
        volts = msg.voltage_battery / 1000.0 if msg.voltage_battery != 0xFFFF else math.nan
        return tm.SysStatus(bool(msg.onboard_control_sensors_health & PREARM_CHECK), float(msg.battery_remaining),
                            volts)
    if kind == "BATTERY_STATUS":
        return tm.Battery(float(msg.battery_remaining))
    if kind == "EKF_STATUS_REPORT":
        return tm.EstimatorStatus(bool(msg.flags & EKF_POSITION_OK) and not msg.flags & EKF_NO_POSITION)
    if kind == "ESTIMATOR_STATUS":
        return tm.EstimatorStatus(bool(msg.flags & ESTIMATOR_POSITION_OK), float(msg.pos_horiz_accuracy))
    if kind == "EXTENDED_SYS_STATE":
        return tm.LandedState(msg.landed_state)
    if kind == "STATUSTEXT":
        text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode("ascii", "replace")
        return tm.StatusText(msg.severity, text.rstrip("\x00").strip())
    if kind == "FENCE_STATUS":
        return tm.FenceStatus(bool(msg.breach_status), msg.breach_count, msg.breach_type)
    if kind == "COMMAND_ACK":
        return tm.CommandAck(msg.command, msg.result)
    if kind == "HOME_POSITION":
        return tm.HomePosition(*home_position(msg))
    if kind == "PARAM_VALUE":
        name = msg.param_id if isinstance(msg.param_id, str) else bytes(msg.param_id).decode("ascii", "replace")
        return tm.ParamValue(name.rstrip("\x00"), msg.param_value, msg.param_type)
    if kind == "AUTOPILOT_VERSION":
        return tm.AutopilotVersion(msg.flight_sw_version)
    if kind == "ODOMETRY" and msg.estimator_type == ESTIMATOR_AUTOPILOT:  # (not a vision system's loopback)
        return tm.EstimatorResets(msg.reset_counter)
    return None
