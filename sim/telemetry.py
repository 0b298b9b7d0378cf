"""What apf-sim streams, on sim time: each message at its own interval (set by
MAV_CMD_SET_MESSAGE_INTERVAL or REQUEST_DATA_STREAM), or once on request
(MAV_CMD_REQUEST_MESSAGE). MAVLink's integer units are made here from the
vehicle's SI state, and every frame conversion goes through apf_gcs.core.frames.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass

from apf_gcs.core import frames
from apf_gcs.mavlink.dialect import mavlink

from .vehicle import Mode, Result

SENSORS = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_PREARM_CHECK)

# telemetry: message name -> default interval in sim seconds
DEFAULT_INTERVALS = {
    "HEARTBEAT": 1.0,
    "ATTITUDE": 0.1,
    "LOCAL_POSITION_NED": 0.1,
    "GLOBAL_POSITION_INT": 0.1,
    "SYS_STATUS": 1.0,
    "EXTENDED_SYS_STATE": 1.0,
    "VFR_HUD": 0.25,
    "SYSTEM_TIME": 1.0,
    "HOME_POSITION": 5.0,
    "EKF_STATUS_REPORT": 1.0,  # ArduPilot's
    "ESTIMATOR_STATUS": 1.0,  # PX4's
    "ODOMETRY": 0.1,  # PX4's: its estimate, with the estimator's reset counter
    "SIM_STATE": 0.02,  # the simulator's truth, as ArduPilot SITL's: off until SET_MESSAGE_INTERVAL asks for it
}
OFF_UNTIL_ASKED = ("SIM_STATE",)
ARDUPILOT_ONLY, PX4_ONLY = ("EKF_STATUS_REPORT",), ("ESTIMATOR_STATUS", "ODOMETRY")
# EKF_STATUS_REPORT's flags as ArduCopter SITL sent them (0xA7 before the EKF uses GPS, 0x33F after)
EKF_FLAGS_NO_POSITION = (mavlink.EKF_ATTITUDE | mavlink.EKF_VELOCITY_HORIZ | mavlink.EKF_VELOCITY_VERT
                         | mavlink.EKF_POS_VERT_ABS | mavlink.EKF_CONST_POS_MODE)
EKF_FLAGS_POSITION = (mavlink.EKF_ATTITUDE | mavlink.EKF_VELOCITY_HORIZ | mavlink.EKF_VELOCITY_VERT
                      | mavlink.EKF_POS_HORIZ_REL | mavlink.EKF_POS_HORIZ_ABS | mavlink.EKF_POS_VERT_ABS
                      | mavlink.EKF_PRED_POS_HORIZ_REL | mavlink.EKF_PRED_POS_HORIZ_ABS)
# REQUEST_DATA_STREAM's stream ids -> the messages they carry here
STREAMS = {
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "EXTENDED_SYS_STATE"),
    mavlink.MAV_DATA_STREAM_POSITION: ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT"),
    mavlink.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE",),
    mavlink.MAV_DATA_STREAM_EXTRA2: ("VFR_HUD",),
    mavlink.MAV_DATA_STREAM_EXTRA3: ("SYSTEM_TIME",),
}
ON_REQUEST = {"AUTOPILOT_VERSION", "HOME_POSITION", *DEFAULT_INTERVALS}


@dataclass(frozen=True)
class Home:
    lat_deg: float = -35.363261  # ArduPilot SITL's default home (CMAC)
    lon_deg: float = 149.165230
    alt_m: float = 584.0


def _cm_s(v_m_s: float) -> int:
    return max(-32768, min(32767, int(round(v_m_s * 100))))


class Telemetry:
    """The streams of one bridge: their intervals and what each message says."""

    def __init__(self, bridge, home: Home, estimator_message: str) -> None:
        self.bridge, self.vehicle, self.home = bridge, bridge.vehicle, home
        others = ARDUPILOT_ONLY if estimator_message == "ESTIMATOR_STATUS" else PX4_ONLY
        self.intervals: dict[str, float | None] = {k: (None if k in OFF_UNTIL_ASKED else v)
                                                   for k, v in DEFAULT_INTERVALS.items() if k not in others}
        self.next_due: dict[str, float] = {name: 0.0 for name in self.intervals}
        self._senders = {name: getattr(self, f"send_{name.lower()}") for name in ON_REQUEST if name not in others}
        self.stats: Counter[str] = bridge.stats

    @property
    def mav(self):
        return self.bridge.mav

    def set_interval(self, name: str | None, interval_us: float) -> tuple[Result, str]:
        if name not in self.intervals or not math.isfinite(interval_us):
            return Result.DENIED, f"Interval: message {name} not streamed"
        if interval_us == -1:
            self.intervals[name] = None
        elif interval_us == 0:
            self.intervals[name] = DEFAULT_INTERVALS[name]
        elif interval_us > 0:
            # faster than the physics step is clamped to it (100 Hz by default)
            self.intervals[name] = max(interval_us * 1e-6, self.vehicle.dt_s)
        else:
            return Result.DENIED, f"Interval: {interval_us} us is not valid"
        interval = self.intervals[name]
        # on the grid of its interval: streams of one rate go out in the same physics steps (in lockstep, one
        # hand-over each; sim/lockstep.py)
        t = self.vehicle.t_s
        self.next_due[name] = math.ceil(t / interval - 1e-9) * interval if interval else t
        return Result.ACCEPTED, ""

    def data_stream(self, stream_id: int, start: bool, rate_hz: float) -> bool:
        """REQUEST_DATA_STREAM; False if the stream id carries nothing here."""
        names = [n for ns in STREAMS.values() for n in ns] if stream_id == 0 else STREAMS.get(stream_id, ())
        for name in names:
            if not start or rate_hz == 0:
                self.intervals[name] = None
            else:
                self.intervals[name] = max(1.0 / rate_hz, self.vehicle.dt_s)
                self.next_due[name] = self.vehicle.t_s
        return bool(names)

    def can_send(self, name: str | None) -> bool:
        return name in self._senders

    def send_due(self) -> None:
        t = self.vehicle.t_s
        for name, interval in self.intervals.items():
            if interval is None or t + 1e-9 < self.next_due[name]:
                continue
            self.send(name)
            nxt = self.next_due[name] + interval
            self.next_due[name] = nxt if nxt > t else t + interval

    @property
    def time_boot_ms(self) -> int:
        return int(round(self.vehicle.t_s * 1000.0)) & 0xFFFFFFFF

    def send(self, name: str) -> None:
        self.stats["tx"] += 1
        self._senders[name]()

    def send_heartbeat(self) -> None:
        v = self.vehicle
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        if v.mode == Mode.GUIDED:
            base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        if v.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        self.mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, self.bridge.AUTOPILOT_ID, base, self.bridge.custom_mode(),
                                int(v.system_status))

    def send_attitude(self) -> None:
        v = self.vehicle
        roll_left, pitch_fwd = v.tilt_flu_rad
        roll, pitch = frames.tilt_flu_to_mavlink(roll_left, pitch_fwd)
        yaw = frames.yaw_enu_to_ned(v.yaw_enu_rad + v.attitude_noise_rad())
        self.mav.attitude_send(self.time_boot_ms, roll + v.attitude_noise_rad(), pitch + v.attitude_noise_rad(), yaw,
                               0.0, 0.0, frames.yaw_rate_enu_to_ned(v.yaw_rate_enu_rad_s))

    def send_local_position_ned(self) -> None:
        v = self.vehicle
        if not v.ekf_ok:
            return  # as ArduPilot: no local position before the EKF has one
        n, e, d = frames.enu_to_ned(v.noisy_position_enu_m())
        vn, ve, vd = frames.enu_to_ned(v.velocity_enu_m_s)
        self.mav.local_position_ned_send(self.time_boot_ms, n, e, d, vn, ve, vd)

    def send_global_position_int(self) -> None:
        v = self.vehicle
        if not v.ekf_ok and v.extnav is not None and v.extnav.enabled:
            return  # no GPS and no external position: no global position either
        pos = v.noisy_position_enu_m()
        lat, lon, alt = frames.ned_to_geodetic(frames.enu_to_ned(pos), self.home.lat_deg, self.home.lon_deg,
                                               self.home.alt_m)
        vn, ve, vd = frames.enu_to_ned(v.velocity_enu_m_s)
        hdg = int(round(math.degrees(frames.yaw_enu_to_ned(v.yaw_enu_rad)) * 100)) % 36000
        self.mav.global_position_int_send(self.time_boot_ms, int(round(lat * 1e7)), int(round(lon * 1e7)),
                                          int(round(alt * 1000)), int(round(pos[2] * 1000)),
                                          _cm_s(vn), _cm_s(ve), _cm_s(vd), hdg)

    def send_sim_state(self) -> None:
        """The truth (the body's own state, no noise, no estimator), as ArduPilot SITL's SIM_STATE."""
        v = self.vehicle
        pos = v.position_enu_m
        lat, lon, alt = frames.ned_to_geodetic(frames.enu_to_ned(pos), self.home.lat_deg, self.home.lon_deg,
                                               self.home.alt_m)
        roll, pitch = frames.tilt_flu_to_mavlink(*v.tilt_flu_rad)
        yaw = frames.yaw_enu_to_ned(v.yaw_enu_rad)
        q = frames.euler_to_quaternion(roll, pitch, yaw)
        vn, ve, vd = frames.enu_to_ned(v.velocity_enu_m_s)
        self.mav.sim_state_send(*q, roll, pitch, yaw, 0.0, 0.0, -9.81, 0.0, 0.0, 0.0, lat, lon, alt, 0.0, 0.0,
                                vn, ve, vd, int(round(lat * 1e7)), int(round(lon * 1e7)))

    def send_sys_status(self) -> None:
        v = self.vehicle
        health = SENSORS if v.prearm_ok else SENSORS & ~mavlink.MAV_SYS_STATUS_PREARM_CHECK
        pct = v.battery_pct
        volts_mv = int(round((10.5 + 2.1 * pct / 100.0) * 1000))  # a 3S pack, 12.6 V full, 10.5 V empty
        self.mav.sys_status_send(SENSORS, SENSORS, health, 100, volts_mv, 500, int(pct), 0, 0, 0, 0, 0, 0)

    def send_estimator_status(self) -> None:
        ok = self.vehicle.ekf_ok
        flags = (mavlink.ESTIMATOR_ATTITUDE | mavlink.ESTIMATOR_VELOCITY_HORIZ | mavlink.ESTIMATOR_VELOCITY_VERT
                 | mavlink.ESTIMATOR_POS_VERT_ABS | (mavlink.ESTIMATOR_POS_HORIZ_REL | mavlink.ESTIMATOR_POS_HORIZ_ABS
                                                     if ok else mavlink.ESTIMATOR_CONST_POS_MODE))
        # its accuracy as PX4's EKF gives it (sqrt of the north and east variances): here the noise it adds
        sd = self.vehicle.p("SIM_POS_NOISE")
        self.mav.estimator_status_send(int(self.vehicle.t_s * 1e6), flags, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1,
                                       math.sqrt(2.0) * sd, sd)

    def send_odometry(self) -> None:
        v = self.vehicle
        if not v.ekf_ok:
            return  # (as its local position)
        n, e, d = frames.enu_to_ned(v.noisy_position_enu_m())
        vn, ve, vd = frames.enu_to_ned(v.velocity_enu_m_s)
        roll, pitch = frames.tilt_flu_to_mavlink(*v.tilt_flu_rad)
        q = frames.euler_to_quaternion(roll, pitch, frames.yaw_enu_to_ned(v.yaw_enu_rad))
        nan21 = [math.nan] * 21
        self.mav.odometry_send(int(v.t_s * 1e6), mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD, n, e, d, q,
                               vn, ve, vd, 0.0, 0.0, frames.yaw_rate_enu_to_ned(v.yaw_rate_enu_rad_s), nan21, nan21,
                               int(v.p("SIM_EKF_RESETS")) % 256, mavlink.MAV_ESTIMATOR_TYPE_AUTOPILOT, 100)

    def send_ekf_status_report(self) -> None:
        flags = EKF_FLAGS_POSITION if self.vehicle.ekf_ok else EKF_FLAGS_NO_POSITION
        self.mav.ekf_status_report_send(flags, 0.1, 0.1, 0.1, 0.1, 0.0)

    def send_extended_sys_state(self) -> None:
        self.mav.extended_sys_state_send(mavlink.MAV_VTOL_STATE_UNDEFINED, int(self.vehicle.landed))

    def send_home_position(self) -> None:
        h = self.home
        self.mav.home_position_send(int(round(h.lat_deg * 1e7)), int(round(h.lon_deg * 1e7)),
                                    int(round(h.alt_m * 1000)), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                                    0.0, 0.0, 0.0, int(self.vehicle.t_s * 1e6))

    def send_system_time(self) -> None:
        self.mav.system_time_send(int(time.time() * 1e6), self.time_boot_ms)

    def send_vfr_hud(self) -> None:
        v = self.vehicle
        ve, vn, vu = v.velocity_enu_m_s
        heading = int(round(math.degrees(frames.yaw_enu_to_ned(v.yaw_enu_rad)))) % 360
        throttle = int(50 + 50 * v.commands[3]) if v.armed else 0
        self.mav.vfr_hud_send(math.hypot(ve, vn), math.hypot(ve, vn), heading, throttle,
                              self.home.alt_m + v.position_enu_m[2], vu)

    def send_autopilot_version(self) -> None:
        caps = (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT)
        # flight_sw_version 4.6.0 official, in ArduPilot's packing (major<<24 | minor<<16 | patch<<8 | type)
        version = (4 << 24) | (6 << 16) | (0 << 8) | mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL
        self.mav.autopilot_version_send(caps, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
                                        0x41504653494D0000 + self.bridge.sysid)
