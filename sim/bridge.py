"""The MAVLink bridge of apf-sim: it owns the pymavlink connection, paces the
fixed physics step against the wall clock (times ``speedup``), streams
telemetry on sim time (``telemetry.py``), and turns messages into calls on the
vehicle.

It speaks through apf_gcs's MAVLink layer (``apf_gcs.mavlink``: the dialect,
datagram peers pinned to their sender, signing, ground stations). With
``sysid_enforce`` (ArduPilot's SYSID_ENFORCE) only the GCS system id
(``gcs_sysid``, SYSID_MYGCS) is obeyed. It presents itself as an ArduPilot
copter (MAV_AUTOPILOT_ARDUPILOTMEGA, MAV_TYPE_QUADROTOR, Copter's custom
modes), so that code which flies it flies ArduCopter unchanged;
:class:`apf_sim.px4.PX4Bridge` presents a PX4 vehicle as PX4. Every bad input
is counted in ``Bridge.stats`` and otherwise ignored.
"""

from __future__ import annotations

import math
import select
import time
from collections import Counter
from collections.abc import Callable
from typing import Any

from apf_gcs.core import frames
from apf_gcs.mavlink.dialect import connect, mavlink, mavutil
from apf_gcs.mavlink.peers import DatagramPeers, count_refusal, enable_signing
from apf_gcs.mavlink.stations import Stations

from .extnav import ExternalNav
from .lockstep import Lockstep
from .params import ParamServer
from .ship import Ship
from .telemetry import Home, Telemetry
from .vehicle import Landed, Result, Vehicle

FORCE_MAGIC = 21196  # MAV_CMD_COMPONENT_ARM_DISARM param2 that forces a disarm (ArduPilot's)
MAX_SPEED_M_S, MAX_POS_M, MAX_RATE_RAD_S = 50.0, 10_000.0, 20.0
LOOPBACK = ("127.", "localhost", "::1", "[::1]")
__all__ = ["Bridge", "Home", "check_loopback", "summary"]


def check_loopback(url: str) -> None:
    """Refuse a listening connection string that binds beyond loopback."""
    kind, _, rest = url.partition(":")
    if kind in ("udpin", "udp", "tcpin"):
        host = rest.rsplit(":", 1)[0]
        if not host.startswith(LOOPBACK):
            raise ValueError(f"{url}: binds to {host!r}, not loopback (pass --allow-remote to allow it)")


class Bridge:
    """One vehicle behind one MAVLink connection, presented as ArduCopter."""

    AUTOPILOT_ID = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    ESTIMATOR_MESSAGE = "EKF_STATUS_REPORT"

    def __init__(self, vehicle: Vehicle, url: str, sysid: int = 1, compid: int = 1, speedup: float = 1.0,
                 home: Home | None = None, signing_key: bytes | None = None, sysid_enforce: bool = False,
                 gcs_sysid: int = 255, stations: Stations | None = None) -> None:
        self.vehicle = vehicle
        self.url = url
        self.sysid, self.compid = sysid, compid
        self.speedup = speedup
        self.home = home = home or Home()
        self.stats: Counter[str] = Counter()
        self.telemetry = Telemetry(self, home, self.ESTIMATOR_MESSAGE)
        self.conn: Any = None  # the pymavlink connection, from open()
        self.peers: DatagramPeers | None = None
        self.signing_key = signing_key
        self.sysid_enforce, self.gcs_sysid = sysid_enforce, gcs_sysid
        self.stations = stations  # --out: ground stations that get a copy of everything sent, and are obeyed
        self.stopping = False
        self.param_server = ParamServer(self)
        self.ship = Ship(vehicle, home)  # SIM_SHIP_ENABLE: a moving deck with its beacon
        # SIM_GPS_ENABLE 0: the estimator's position only from external navigation (ArduPilot: after an origin)
        vehicle.extnav = self.extnav = ExternalNav(
            vehicle, self.stats, self.statustext, lambda origin, t_us: self.mav.gps_global_origin_send(*origin, t_us),
            needs_origin=self.ESTIMATOR_MESSAGE == "EKF_STATUS_REPORT")
        # built once: on_<type> for what comes in: the bridge's own, its parameter server's, its external nav's
        self._handlers = {name[3:].upper(): getattr(obj, name) for obj in (self, self.param_server, self.extnav)
                          for name in dir(obj) if name.startswith("on_")}
        self.watchdog: Callable[[], bool] | None = None  # checked once a wall second; False stops the loop
        self.lockstep: Lockstep | None = None  # --lockstep: each step waits for the controller (sim/lockstep.py)

    # --- connection ---------------------------------------------------------------
    def open(self) -> None:
        self.conn = connect(self.url, source_system=self.sysid, source_component=self.compid, autoreconnect=True)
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
        self.ship.open(self.conn, self.mav.signing if self.signing_key is not None else None)

    def close(self) -> None:
        if self.conn is not None:
            self.conn.close()
        if self.stations is not None:
            self.stations.close()

    # --- the loop -----------------------------------------------------------------
    def run(self, duration_s: float | None = None) -> None:
        """Pace physics and telemetry until ``stopping`` (or sim time reaches duration_s)."""
        if self.lockstep is not None:
            self.lockstep.run(duration_s)
            if self.lockstep.on or self.stopping:
                return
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
                self.ship.step(dt)
                k += 1
                self.telemetry.send_due()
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
            self.telemetry.send(then_send)  # the message itself follows its ACK

    def on_set_mode(self, msg) -> None:
        if not msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return self.ack(mavlink.MAVLINK_MSG_ID_SET_MODE, Result.DENIED, "Mode: custom-mode flag not set", msg)
        res, text = self.vehicle.set_mode(self.decode_custom_mode(msg.custom_mode))
        self.ack(mavlink.MAVLINK_MSG_ID_SET_MODE, res, text if res != Result.ACCEPTED else "", msg)

    def decode_mode(self, p2: float, p3: float) -> int | None:
        """DO_SET_MODE's custom mode (ArduPilot: param2)."""
        return int(p2)

    def decode_custom_mode(self, custom_mode: int) -> int | None:
        """SET_MODE's custom_mode as the vehicle's mode number."""
        return custom_mode

    def custom_mode(self) -> int:
        """HEARTBEAT.custom_mode of the vehicle's mode, in this autopilot's encoding."""
        return int(self.vehicle.mode)

    def _msg_name(self, msgid: float) -> str | None:
        if not math.isfinite(msgid) or msgid != int(msgid):
            return None
        cls = mavlink.mavlink_map.get(int(msgid))
        return cls.msgname if cls is not None else None

    def set_interval(self, msgid: float, interval_us: float) -> tuple[Result, str]:
        return self.telemetry.set_interval(self._msg_name(msgid), interval_us)

    def request_message(self, msgid: float) -> tuple[Result, str, str | None]:
        """(result, reason, the message to send after the ACK)."""
        name = self._msg_name(msgid)
        if name is None or not self.telemetry.can_send(name):
            return Result.DENIED, f"Request: message {msgid} not available", None
        return Result.ACCEPTED, "", name

    def on_request_data_stream(self, msg) -> None:
        if not self.telemetry.data_stream(msg.req_stream_id, msg.start_stop != 0, msg.req_message_rate):
            self.stats["refused_stream"] += 1

    def on_timesync(self, msg) -> None:
        if msg.tc1 == 0:  # a request: answer with our time, in ns
            self.mav.timesync_send(int(self.vehicle.t_s * 1e9), msg.ts1)
        elif self.lockstep is not None:  # an answer: the controller's, to our step's hand-over
            self.lockstep.answered(msg.ts1)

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
        yaw_rate = None if rates else frames.yaw_rate_ned_to_enu(msg.body_yaw_rate)
        if att_ign:  # pure rate control: level tilt, integrate nothing but the yaw rate
            self.vehicle.attitude_setpoint(0.0, 0.0, None, yaw_rate, msg.thrust)
            return
        if abs(math.sqrt(sum(c * c for c in msg.q)) - 1.0) > 1e-3:
            return self.refuse_setpoint("quaternion")
        roll, pitch, yaw = frames.quaternion_to_euler(tuple(msg.q))
        roll_left, pitch_fwd = frames.tilt_mavlink_to_flu(roll, pitch)
        # the thrust as the vehicle reads it: ArduPilot a climb rate (0.5 holds), PX4 collective thrust
        self.vehicle.attitude_setpoint(roll_left, pitch_fwd, frames.yaw_ned_to_enu(yaw), yaw_rate, msg.thrust)

    @property
    def time_boot_ms(self) -> int:
        return self.telemetry.time_boot_ms


def summary(bridge: Bridge) -> dict:
    v = bridge.vehicle
    link = dict(bridge.peers.stats) if bridge.peers is not None else {}
    stations = {f"stations_{k}": n for k, n in bridge.stations.stats.items()} if bridge.stations else {}
    ship = bridge.ship
    return {"sim_time_s": round(v.t_s, 3), **link, **stations, **dict(bridge.stats), **v.counters,
            "mode": v.mode.name, "armed": v.armed, "landed": Landed(v.landed).name,
            **({"ship": ship.report()} if ship.enabled else {})}
