"""The MAVLink bridge of apf-sim: it owns the pymavlink connection, paces the
fixed physics step against the wall clock (times ``speedup``), streams
telemetry on sim time, and turns messages into calls on the Vehicle.

This is the only module of ``sim`` that imports pymavlink (besides the core's
``apf_gcs.peers``, which reads its UDP sockets: one parser per sender, the
first peer pinned, signing). With ``sysid_enforce`` (ArduPilot's
SYSID_ENFORCE) only the GCS system id (``gcs_sysid``, SYSID_MYGCS) is obeyed. It presents itself
as an ArduPilot copter (MAV_AUTOPILOT_ARDUPILOTMEGA, MAV_TYPE_QUADROTOR,
Copter's custom modes) so that code which flies it flies ArduCopter unchanged.
Every bad input is counted in ``Bridge.stats`` and otherwise ignored.
"""

from __future__ import annotations

import math
import os
import select
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

os.environ["MAVLINK20"] = "1"  # MAVLink 2, chosen before pymavlink is imported
from pymavlink import mavutil  # noqa: E402

from apf_gcs import frames  # noqa: E402
from apf_gcs.peers import DatagramPeers, enable_signing, count_refusal  # noqa: E402
from apf_gcs.stations import Stations  # noqa: E402

from .vehicle import Landed, Mode, Result, Vehicle  # noqa: E402

# the vehicle's modes as PX4 names them (pymavlink's px4_map); HEARTBEAT custom_mode = main << 16 | sub << 24
PX4_NAMES = {Mode.GUIDED: "OFFBOARD", Mode.LOITER: "LOITER", Mode.LAND: "LAND", Mode.POSHOLD: "POSCTL",
             Mode.STABILIZE: "STABILIZED", Mode.ALT_HOLD: "ALTCTL"}
PX4_MAIN_SUB = {mode: tuple(mavutil.px4_map[name][1:]) for mode, name in PX4_NAMES.items()}
PX4_BY_MAIN_SUB = {v: k for k, v in PX4_MAIN_SUB.items()}

mavlink = mavutil.mavlink
FORCE_MAGIC = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2 that forces a disarm
PREARM_OK = 0x10000000  # MAV_SYS_STATUS_PREARM_CHECK
SENSORS = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | mavlink.MAV_SYS_STATUS_SENSOR_GPS | PREARM_OK)

# telemetry: message name -> default interval in sim seconds (None: only on request)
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
}
# EKF_STATUS_REPORT flags as ArduCopter SITL sent them: before the EKF uses GPS, then after
EKF_FLAGS_NO_POSITION = 0xA7
EKF_FLAGS_POSITION = 0x33F
# REQUEST_DATA_STREAM's stream ids -> the messages they carry here
STREAMS = {
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "EXTENDED_SYS_STATE"),
    mavlink.MAV_DATA_STREAM_POSITION: ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT"),
    mavlink.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE",),
    mavlink.MAV_DATA_STREAM_EXTRA2: ("VFR_HUD",),
    mavlink.MAV_DATA_STREAM_EXTRA3: ("SYSTEM_TIME",),
}
ON_REQUEST = {"AUTOPILOT_VERSION", "HOME_POSITION", *DEFAULT_INTERVALS}
MAX_SPEED_M_S, MAX_POS_M, MAX_RATE_RAD_S = 50.0, 10_000.0, 20.0
LOOPBACK = ("127.", "localhost", "::1", "[::1]")


@dataclass(frozen=True)
class Home:
    lat_deg: float = -35.363261  # ArduPilot SITL's default home (CMAC)
    lon_deg: float = 149.165230
    alt_m: float = 584.0


def check_loopback(url: str) -> None:
    """Refuse a listening connection string that binds beyond loopback."""
    kind, _, rest = url.partition(":")
    if kind in ("udpin", "udp", "tcpin"):
        host = rest.rsplit(":", 1)[0]
        if not host.startswith(LOOPBACK):
            raise ValueError(f"{url}: binds to {host!r}, not loopback (pass --allow-remote to allow it)")


class Bridge:
    """One vehicle behind one MAVLink connection."""

    def __init__(self, vehicle: Vehicle, url: str, sysid: int = 1, compid: int = 1, speedup: float = 1.0,
                 home: Home = Home(), signing_key: bytes | None = None, sysid_enforce: bool = False,
                 gcs_sysid: int = 255, stations: Stations | None = None) -> None:
        self.vehicle = vehicle
        self.px4 = vehicle.px4
        self.url = url
        self.sysid, self.compid = sysid, compid
        self.speedup = speedup
        self.home = home
        self.stats: Counter[str] = Counter()
        self.intervals: dict[str, float | None] = dict(DEFAULT_INTERVALS)
        del self.intervals["ESTIMATOR_STATUS" if not self.px4 else "EKF_STATUS_REPORT"]  # the other autopilot's
        self.next_due: dict[str, float] = {name: 0.0 for name in self.intervals}
        self.conn: Any = None  # the pymavlink connection, from open()
        self.peers: DatagramPeers | None = None
        self.signing_key = signing_key
        self.sysid_enforce, self.gcs_sysid = sysid_enforce, gcs_sysid
        self.stations = stations  # --out: ground stations that get a copy of everything sent, and are obeyed
        self.stopping = False
        # method tables, built once: on_<type> for what comes in, send_<name> for what goes out
        self._handlers = {name[3:].upper(): getattr(self, name) for name in dir(self) if name.startswith("on_")}
        self._senders = {name: getattr(self, f"send_{name.lower()}") for name in ON_REQUEST}
        self.watchdog: Callable[[], bool] | None = None  # checked once a wall second; False stops the loop

    # --- connection ---------------------------------------------------------------
    def open(self) -> None:
        self.conn = mavutil.mavlink_connection(self.url, source_system=self.sysid, source_component=self.compid,
                                               dialect="ardupilotmega", autoreconnect=True)
        self.conn.mav.robust_parsing = True  # bad bytes become BAD_DATA, never an exception
        self.conn.first_byte = False  # never switch protocol on a stranger's first byte
        self.mav = self.conn.mav
        if self.signing_key is not None:
            enable_signing(self.mav, self.signing_key)
        if isinstance(self.conn, mavutil.mavudp):
            self.peers = DatagramPeers(self.conn, {self.gcs_sysid} if self.sysid_enforce else None)
        if self.stations is not None:
            stations = self.stations
            self.mav.set_send_callback(lambda msg, *_args, **_kw: stations.copy(msg.get_msgbuf()))

    def close(self) -> None:
        if self.conn is not None:
            self.conn.close()
        if self.stations is not None:
            self.stations.close()

    # --- the loop -----------------------------------------------------------------
    def run(self, duration_s: float | None = None) -> None:
        """Pace physics and telemetry until ``stopping`` (or sim time reaches duration_s)."""
        dt = self.vehicle.dt_s
        wall_step = dt / self.speedup
        wall0 = time.monotonic()
        next_watch = wall0 + 1.0
        k = 0
        while not self.stopping:
            if self.watchdog is not None and time.monotonic() >= next_watch:
                next_watch += 1.0
                if not self.watchdog():
                    self.stats["watchdog_stop"] += 1
                    break
            due = int((time.monotonic() - wall0) / wall_step) - k
            if due > max(10, int(0.25 / wall_step)):  # stalled (a paused process): don't burst, rebase
                self.stats["overruns"] += 1
                wall0 += (due - 1) * wall_step
                due = 1
            for _ in range(due):
                if (text := self.vehicle.step()) is not None:
                    self.statustext(text, mavlink.MAV_SEVERITY_INFO)
                k += 1
                self.send_due_telemetry()
            self.drain()
            if duration_s is not None and self.vehicle.t_s >= duration_s:
                break
            wait = wall0 + (k + 1) * wall_step - time.monotonic()
            if wait > 0:
                self.wait_readable(wait)

    def wait_readable(self, timeout_s: float) -> None:
        fd = getattr(self.conn, "fd", None)
        if fd is None:
            time.sleep(min(timeout_s, 0.001))
            return
        try:
            select.select([fd], [], [], timeout_s)
        except (OSError, ValueError):
            time.sleep(min(timeout_s, 0.001))

    def drain(self, limit: int = 2000) -> None:
        """Handle every message waiting, at most ``limit`` per call (the stations' too)."""
        if self.stations is not None:
            for msg in self.stations.read(limit):
                self.handle(msg)
        if self.peers is not None:
            for msg in self.peers.read(limit):
                self.handle(msg)
            return
        for _ in range(limit):
            try:
                msg = self.conn.recv_msg()
            except (OSError, ValueError, TypeError, IndexError) as exc:  # a broken frame inside pymavlink
                self.stats["bad_data"] += 1
                self.stats[f"recv_error_{type(exc).__name__}"] += 1
                continue
            if msg is None:
                return
            self.handle(msg)

    # --- incoming -------------------------------------------------------------------
    def handle(self, msg) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA" or kind.startswith("UNKNOWN_"):  # UNKNOWN_: an id no dialect defines
            count_refusal(self.stats, msg)
            return
        if self.sysid_enforce and msg.get_srcSystem() != self.gcs_sysid:
            self.stats["ignored_not_gcs_sysid"] += 1  # SYSID_ENFORCE: only our GCS is obeyed
            return
        self.stats["rx"] += 1
        handler = self._handlers.get(kind)
        if handler is None:
            self.stats["ignored_msgs"] += 1
            return
        if hasattr(msg, "target_system") and msg.target_system not in (0, self.sysid):
            self.stats["not_for_us"] += 1
            return
        try:
            handler(msg)
        except (ValueError, TypeError, OverflowError, KeyError, UnicodeError) as exc:
            # a message pymavlink decoded but whose content cannot be used
            self.stats["refused_malformed"] += 1
            self.stats[f"handler_error_{type(exc).__name__}"] += 1

    def on_heartbeat(self, msg) -> None:
        self.stats["gcs_heartbeats"] += 1

    def ack(self, command: int, result: Result, text: str = "", msg=None) -> None:
        if result != Result.ACCEPTED:
            self.stats["commands_refused"] += 1
            if text:
                self.statustext(text, mavlink.MAV_SEVERITY_WARNING)
        src_sys = msg.get_srcSystem() if msg is not None else 0
        src_comp = msg.get_srcComponent() if msg is not None else 0
        self.mav.command_ack_send(command, int(result), 0, 0, src_sys, src_comp)

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_INFO) -> None:
        self.mav.statustext_send(severity, text.encode("ascii", "replace")[:50])

    def on_command_long(self, msg) -> None:
        self.command(msg, msg.command, [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                                        msg.param7])

    def on_command_int(self, msg) -> None:
        # COMMAND_INT carries x, y as integers (lat/lon e7); none of ours use them
        self.command(msg, msg.command, [msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y),
                                        msg.z])

    def command(self, msg, cmd: int, p: list[float]) -> None:
        self.stats["commands"] += 1
        v = self.vehicle
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if not math.isfinite(p[0]) or p[0] not in (0.0, 1.0):
                return self.ack(cmd, Result.DENIED, f"Arm: param1 must be 0 or 1, got {p[0]}", msg)
            res, text = v.arm(p[0] == 1.0, force=(p[1] == FORCE_MAGIC))
        elif cmd == mavlink.MAV_CMD_DO_SET_MODE:
            if not all(math.isfinite(x) for x in p[:2]) or not int(p[0]) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return self.ack(cmd, Result.DENIED, "Mode: needs the custom-mode flag and a custom mode", msg)
            res, text = v.set_mode(self.decode_mode(p[1], p[2]))
        elif cmd == mavlink.MAV_CMD_NAV_TAKEOFF:
            res, text = v.takeoff(p[6])
        elif cmd == mavlink.MAV_CMD_NAV_LAND:
            res, text = v.land()
        elif cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            res, text = self.set_interval(p[0], p[1])
        elif cmd == mavlink.MAV_CMD_REQUEST_MESSAGE:
            res, text, then_send = self.request_message(p[0])
        elif cmd == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            res, text, then_send = self.request_message(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        else:
            res, text = Result.UNSUPPORTED, ""
        self.ack(cmd, res, text if res != Result.ACCEPTED else "", msg)
        if cmd in (mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES) and then_send:
            self.send(then_send)  # the message itself follows its ACK

    def on_set_mode(self, msg) -> None:
        if not msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return self.ack(mavlink.MAVLINK_MSG_ID_SET_MODE, Result.DENIED, "Mode: custom-mode flag not set", msg)
        cm = msg.custom_mode
        res, text = self.vehicle.set_mode(self.decode_mode((cm >> 16) & 0xFF, (cm >> 24) & 0xFF) if self.px4 else cm)
        self.ack(mavlink.MAVLINK_MSG_ID_SET_MODE, res, text if res != Result.ACCEPTED else "", msg)

    def decode_mode(self, p2: float, p3: float) -> int | None:
        """DO_SET_MODE's custom mode (ArduPilot: param2) or main and sub mode (PX4: params 2, 3)."""
        if not self.px4:
            return int(p2)
        mode = PX4_BY_MAIN_SUB.get((int(p2), int(p3)))
        return int(mode) if mode is not None else None

    def custom_mode(self) -> int:
        """HEARTBEAT.custom_mode of the vehicle's mode, in this autopilot's encoding."""
        mode = self.vehicle.mode
        if not self.px4:
            return int(mode)
        main, sub = PX4_MAIN_SUB[mode]
        return (main << 16) | (sub << 24)

    def _msg_name(self, msgid: float) -> str | None:
        if not math.isfinite(msgid) or msgid != int(msgid):
            return None
        cls = mavlink.mavlink_map.get(int(msgid))
        return cls.msgname if cls is not None else None

    def set_interval(self, msgid: float, interval_us: float) -> tuple[Result, str]:
        name = self._msg_name(msgid)
        if name not in self.intervals or not math.isfinite(interval_us):
            return Result.DENIED, f"Interval: message {msgid} not streamed"
        if self.px4 and name == "HEARTBEAT":
            return Result.FAILED, ""  # PX4's heartbeat rate is fixed
        if interval_us == -1:
            self.intervals[name] = None
        elif interval_us == 0:
            self.intervals[name] = DEFAULT_INTERVALS[name]
        elif interval_us > 0:
            # faster than the physics step is clamped to it (100 Hz by default)
            self.intervals[name] = max(interval_us * 1e-6, self.vehicle.dt_s)
        else:
            return Result.DENIED, f"Interval: {interval_us} us is not valid"
        self.next_due[name] = self.vehicle.t_s
        return Result.ACCEPTED, ""

    def request_message(self, msgid: float) -> tuple[Result, str, str | None]:
        """(result, reason, the message to send after the ACK)."""
        name = self._msg_name(msgid)
        if name not in ON_REQUEST:
            return Result.DENIED, f"Request: message {msgid} not available", None
        return Result.ACCEPTED, "", name

    def on_request_data_stream(self, msg) -> None:
        names = [n for sid, ns in STREAMS.items() for n in ns] if msg.req_stream_id == 0 else \
            STREAMS.get(msg.req_stream_id, ())
        if not names:
            self.stats["refused_stream"] += 1
            return
        for name in names:
            if msg.start_stop == 0 or msg.req_message_rate == 0:
                self.intervals[name] = None
            else:
                self.intervals[name] = max(1.0 / msg.req_message_rate, self.vehicle.dt_s)
                self.next_due[name] = self.vehicle.t_s

    def on_timesync(self, msg) -> None:
        if msg.tc1 == 0:  # a request: answer with our time, in ns
            self.mav.timesync_send(int(self.vehicle.t_s * 1e9), msg.ts1)

    # --- parameters -----------------------------------------------------------------
    def send_param(self, name: str) -> None:
        names = list(self.vehicle.params)
        self.mav.param_value_send(name.encode(), float(self.vehicle.params[name].value),
                                  mavlink.MAV_PARAM_TYPE_REAL32, len(names), names.index(name))

    def on_param_request_list(self, msg) -> None:
        for name in self.vehicle.params:
            self.send_param(name)

    def _param_name(self, raw) -> str:
        return raw.decode("ascii", "replace") if isinstance(raw, bytes) else str(raw)

    def on_param_request_read(self, msg) -> None:
        names = list(self.vehicle.params)
        if 0 <= msg.param_index < len(names):
            return self.send_param(names[msg.param_index])
        name = self._param_name(msg.param_id).rstrip("\x00")
        if name in self.vehicle.params:
            return self.send_param(name)
        self.stats["unknown_param"] += 1

    def on_param_set(self, msg) -> None:
        name = self._param_name(msg.param_id).rstrip("\x00")
        param = self.vehicle.params.get(name)
        if param is None:
            self.stats["unknown_param"] += 1
            return self.statustext(f"Param: unknown {name[:30]}", mavlink.MAV_SEVERITY_WARNING)
        value = msg.param_value
        if not math.isfinite(value) or not param.lo <= value <= param.hi:
            self.stats["refused_param"] += 1
            self.statustext(f"Param: {name} {value} not in {param.lo:g}..{param.hi:g}", mavlink.MAV_SEVERITY_WARNING)
        else:
            param.value = float(value)
        self.send_param(name)  # the protocol's answer either way: the value now in force

    # --- setpoints --------------------------------------------------------------------
    def refuse_setpoint(self, why: str) -> None:
        self.stats["refused_setpoints"] += 1
        self.stats[f"refused_{why}"] += 1

    def on_set_position_target_local_ned(self, msg) -> None:
        m = msg.type_mask
        pos_ign = m & 0b111 == 0b111
        vel_ign = m & 0b111000 == 0b111000
        acc_ign = m & 0b111000000 == 0b111000000
        yaw_ign, rate_ign = bool(m & 1024), bool(m & 2048)
        if msg.coordinate_frame != mavlink.MAV_FRAME_LOCAL_NED:
            return self.refuse_setpoint("frame")
        if not acc_ign or (m & 0b111 not in (0, 0b111)) or (m & 0b111000 not in (0, 0b111000)):
            return self.refuse_setpoint("type_mask")  # acceleration, or a partial 3-axis group
        yaw = None if yaw_ign else msg.yaw
        rate = None if rate_ign else msg.yaw_rate
        if yaw is not None and not (math.isfinite(yaw) and abs(yaw) <= 2 * math.pi):
            return self.refuse_setpoint("value")
        if rate is not None and not (math.isfinite(rate) and abs(rate) <= MAX_RATE_RAD_S):
            return self.refuse_setpoint("value")
        yaw_enu = None if yaw is None else frames.yaw_ned_to_enu(yaw)
        rate_enu = None if rate is None else frames.yaw_rate_ned_to_enu(rate)
        if not vel_ign and pos_ign:
            vel = (msg.vx, msg.vy, msg.vz)
            if not all(math.isfinite(x) and abs(x) <= MAX_SPEED_M_S for x in vel):
                return self.refuse_setpoint("value")
            self.vehicle.velocity_setpoint(frames.ned_to_enu(vel), yaw_enu, rate_enu)
        elif not pos_ign and vel_ign:
            pos = (msg.x, msg.y, msg.z)
            if not all(math.isfinite(x) and abs(x) <= MAX_POS_M for x in pos):
                return self.refuse_setpoint("value")
            self.vehicle.position_setpoint(frames.ned_to_enu(pos), yaw_enu)
        else:
            return self.refuse_setpoint("type_mask")  # position with velocity, or nothing at all

    def on_set_attitude_target(self, msg) -> None:
        m = msg.type_mask
        att_ign, thrust_ign, rates = bool(m & 128), bool(m & 64), m & 0b111
        if thrust_ign or rates not in (0, 0b111) or (att_ign and rates != 0):
            return self.refuse_setpoint("type_mask")
        if not all(math.isfinite(x) for x in (*msg.q, msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate,
                                              msg.thrust)):
            return self.refuse_setpoint("value")
        if not 0.0 <= msg.thrust <= 1.0 or abs(msg.body_yaw_rate) > MAX_RATE_RAD_S:
            return self.refuse_setpoint("value")
        climb = 2.0 * msg.thrust - 1.0  # ArduPilot: thrust as climb rate, 0.5 holds
        yaw_rate = None if rates else frames.yaw_rate_ned_to_enu(msg.body_yaw_rate)
        setpoint = self.vehicle.attitude_setpoint
        if self.px4:  # PX4: normalised collective thrust
            def setpoint(roll, pitch, yaw, rate, _climb):
                return self.vehicle.collective_thrust_setpoint(roll, pitch, yaw, rate, msg.thrust)
        if att_ign:  # pure rate control: level tilt, integrate nothing but the yaw rate
            setpoint(0.0, 0.0, None, yaw_rate, climb)
            return
        if abs(math.sqrt(sum(c * c for c in msg.q)) - 1.0) > 1e-3:
            return self.refuse_setpoint("quaternion")
        roll, pitch, yaw = frames.quaternion_to_euler(tuple(msg.q))
        roll_left, pitch_fwd = frames.tilt_mavlink_to_flu(roll, pitch)
        setpoint(roll_left, pitch_fwd, frames.yaw_ned_to_enu(yaw), yaw_rate, climb)

    # --- outgoing ---------------------------------------------------------------------
    def send_due_telemetry(self) -> None:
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
        autopilot = mavlink.MAV_AUTOPILOT_PX4 if self.px4 else mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        self.mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, autopilot, base, self.custom_mode(), int(v.system_status))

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
        pos = v.noisy_position_enu_m()
        lat, lon, alt = frames.ned_to_geodetic(frames.enu_to_ned(pos), self.home.lat_deg, self.home.lon_deg,
                                               self.home.alt_m)
        vn, ve, vd = frames.enu_to_ned(v.velocity_enu_m_s)
        hdg = int(round(math.degrees(frames.yaw_enu_to_ned(v.yaw_enu_rad)) * 100)) % 36000
        self.mav.global_position_int_send(self.time_boot_ms, int(round(lat * 1e7)), int(round(lon * 1e7)),
                                          int(round(alt * 1000)), int(round(pos[2] * 1000)),
                                          _cm_s(vn), _cm_s(ve), _cm_s(vd), hdg)

    def send_sys_status(self) -> None:
        health = SENSORS if self.vehicle.prearm_ok else SENSORS & ~PREARM_OK
        self.mav.sys_status_send(SENSORS, SENSORS, health, 100, 12400, 500, 90, 0, 0, 0, 0, 0, 0)

    def send_estimator_status(self) -> None:
        ok = self.vehicle.ekf_ok
        flags = (mavlink.ESTIMATOR_ATTITUDE | mavlink.ESTIMATOR_VELOCITY_HORIZ | mavlink.ESTIMATOR_VELOCITY_VERT
                 | mavlink.ESTIMATOR_POS_VERT_ABS | (mavlink.ESTIMATOR_POS_HORIZ_REL | mavlink.ESTIMATOR_POS_HORIZ_ABS
                                                     if ok else mavlink.ESTIMATOR_CONST_POS_MODE))
        self.mav.estimator_status_send(int(self.vehicle.t_s * 1e6), flags, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.0, 0.0)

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
        self.mav.autopilot_version_send(caps, (4 << 24) | (6 << 16) | (0 << 8) | 255, 0, 0, 0, [0] * 8, [0] * 8,
                                        [0] * 8, 0, 0, 0x41504653494D0000 + self.sysid)


def _cm_s(v_m_s: float) -> int:
    return max(-32768, min(32767, int(round(v_m_s * 100))))


def summary(bridge: Bridge) -> dict:
    v = bridge.vehicle
    link = dict(bridge.peers.stats) if bridge.peers is not None else {}
    stations = {f"stations_{k}": n for k, n in bridge.stations.stats.items()} if bridge.stations else {}
    return {"sim_time_s": round(v.t_s, 3), **link, **stations, **dict(bridge.stats), **v.counters,
            "mode": v.mode.name, "armed": v.armed, "landed": Landed(v.landed).name}
