"""The MAVLink link: one connection, one reader, many subscribers, and one object
per job for what is sent (``commands``, ``params``, ``setpoints``), as cflib's
``Crazyflie`` composes its ``commander`` and ``param``.

It hides pymavlink's rough edges (style.md, point 7):

* MAVLink 2 is chosen once, in ``dialect``, and the link never switches
  protocol on a stranger's first byte.
* One reader drains the socket (``loop.add_reader``, never a blocking
  ``recv_match``) and fans every message out to any number of subscribers;
  nothing is silently dropped except by a full subscriber queue, and that is
  counted.
* ``Link.open`` is an async factory with a timeout; constructors do no I/O.
* A UDP socket is read datagram by datagram through ``peers.DatagramPeers``:
  one parser per sender, pinned to the vehicle's peer; MAVLink 2 signing
  with ``signing_key``.
* Commands are sent here; their ACKs come back through the reader, and the
  flight's transactions (``flight.commands``) wait, retry and judge them.
* Both directions are written to a .tlog (8-byte big-endian microseconds,
  then the raw frame), the format mavlogdump.py and MAVExplorer read.

Units and frames: what is sent is SI (m, m/s, rad, s) in MAVLink's frames
(NED, FRD), as the callers converted it through ``core.frames``; ``decode``
turns what comes in into telemetry events the same way.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import math
import socket
import struct
import time
from collections import Counter
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any
from pathlib import Path

from apf_gcs.core.argtypes import connection_string
from apf_gcs.core.errors import ConfigError, LinkTimeout, VehicleUnreachable

from .dialect import connect, mavlink, mavutil
from .peers import DatagramPeers, count_refusal, enable_signing
from .stations import Stations

# use vx, vy, vz and yaw_rate: ignore position, acceleration and yaw (1479)
TYPE_MASK_VELOCITY_YAW_RATE = (mavlink.POSITION_TARGET_TYPEMASK_X_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_Y_IGNORE
                               | mavlink.POSITION_TARGET_TYPEMASK_Z_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
                               | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
                               | mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE)
UDP_RECEIVE_BUFFER_BYTES = 4 << 20


def message_id(name: str) -> int:
    return getattr(mavlink, f"MAVLINK_MSG_ID_{name}")


@dataclass(frozen=True, slots=True)
class Received:
    """A message and when it arrived (time.monotonic(), s)."""

    msg: Any  # a pymavlink MAVLink_message
    rx_mono_s: float

    @property
    def type(self) -> str:
        return self.msg.get_type()

    @property
    def sysid(self) -> int:
        return self.msg.get_srcSystem()

    @property
    def compid(self) -> int:
        return self.msg.get_srcComponent()


class Subscription:
    """A bounded queue of the messages of some types from some system."""

    def __init__(self, link: Link, types: Iterable[str] | None, sysid: int | None, maxsize: int) -> None:
        self._link = link
        self.types = frozenset(types) if types is not None else None
        self.sysid = sysid
        self.queue: asyncio.Queue[Received] = asyncio.Queue(maxsize)
        self.dropped = 0

    def wants(self, r: Received) -> bool:
        return (self.types is None or r.type in self.types) and (self.sysid is None or r.sysid == self.sysid)

    def offer(self, r: Received) -> None:
        if self.queue.full():  # keep the newest: drop the oldest, and count it
            self.queue.get_nowait()
            self.dropped += 1
        self.queue.put_nowait(r)

    async def get(self, timeout_s: float, what: str | None = None) -> Received:
        try:
            return await asyncio.wait_for(self.queue.get(), timeout_s)
        except TimeoutError:
            raise LinkTimeout(what or f"{'/'.join(sorted(self.types or ['any message']))}", timeout_s) from None

    def close(self) -> None:
        self._link.unsubscribe(self)

    def __enter__(self) -> Subscription:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Tlog:
    """A telemetry log of both directions, as MAVProxy writes them."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._f = path.open("wb")
        self.frames = 0

    def write(self, frame: bytes, wall_s: float | None = None) -> None:
        usec = int((time.time() if wall_s is None else wall_s) * 1e6)
        self._f.write(struct.pack(">Q", usec) + frame)
        self.frames += 1

    def flush(self) -> None:
        if not self._f.closed:
            self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()


class Link:
    """One MAVLink connection, one reader, many subscribers."""

    def __init__(self, conn, tlog: Tlog | None) -> None:
        self.conn = conn
        self.mav = conn.mav
        self.tlog = tlog
        self.stats: Counter[str] = Counter()
        self._subs: list[Subscription] = []
        self._listeners: list[Callable[[Received], None]] = []
        self._batch_listeners: list[Callable[[], None]] = []
        self.peers: DatagramPeers | None = None
        self.stations: Stations | None = None
        self.commands, self.params, self.setpoints = Commands(self.mav), Params(self.mav), Setpoints(self.mav)
        self.external_nav = ExternalNav(self.mav)
        self.mav.set_send_callback(self._on_send)

    @classmethod
    async def open(cls, url: str, *, timeout_s: float = 5.0, source_system: int = 255, source_component: int = 190,
                   tlog_path: Path | None = None, wanted_sysids: set[int] | None = None,
                   signing_key: bytes | None = None) -> Link:
        """Open a pymavlink connection string (udpin:, udpout:, udp:, tcp:, tcpin:, serial)."""
        def open_connection():
            return connect(url, source_system=source_system, source_component=source_component,
                           autoreconnect=True, retries=1)

        try:
            url = connection_string(url)
        except ValueError as exc:
            raise ConfigError(f"--connect {exc}") from None
        try:
            conn = await asyncio.wait_for(asyncio.to_thread(open_connection), timeout_s)
        except TimeoutError:
            raise LinkTimeout(f"the connection {url}", timeout_s) from None
        except OSError as exc:
            why = exc.strerror or str(exc)
            if exc.errno in (errno.EADDRINUSE, errno.EADDRNOTAVAIL, errno.EACCES):  # ours to fix: a bind
                raise ConfigError(f"cannot open {url}: {why} (the address {url.split(':', 1)[-1]})") from None
            raise VehicleUnreachable(f"cannot reach the vehicle at {url}: {why}") from None
        except ModuleNotFoundError as exc:
            raise ConfigError(f"cannot open {url}: {exc} (pip install pyserial)") from None
        except (ValueError, OverflowError) as exc:
            raise ConfigError(f"cannot open {url}: {exc}") from None
        except Exception as exc:  # noqa: BLE001 - pyserial's SerialException and kin: one line, exit 3
            raise VehicleUnreachable(f"cannot reach the vehicle at {url}: {exc}") from None
        conn.mav.robust_parsing = True
        conn.first_byte = False
        sock = getattr(conn, "port", None)
        if isinstance(sock, socket.socket) and sock.type == socket.SOCK_DGRAM:
            # room for seconds of a chatty autopilot (PX4 SITL: ~150 kB/s at speed-up 10), so that a
            # stall of this process loses nothing, its failsafe's HEARTBEAT included (the OS may cap it)
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UDP_RECEIVE_BUFFER_BYTES)
        if signing_key is not None:
            enable_signing(conn.mav, signing_key)
        link = cls(conn, Tlog(tlog_path) if tlog_path else None)
        if isinstance(conn, mavutil.mavudp):
            link.peers = DatagramPeers(conn, wanted_sysids)
            link.stats = link.peers.stats  # one set of counts for the socket
        return link

    @property
    def local_port(self) -> int | None:
        port = getattr(self.conn, "port", None)
        with contextlib.suppress(OSError, AttributeError):
            return int(port.getsockname()[1]) if port is not None else None
        return None

    def forward(self, stations: Stations, signing_key: bytes | None = None) -> None:
        """Copy every frame the vehicle sends to ``stations``, and route what they send
        to the vehicle (signed on with ``signing_key`` if the link is signed)."""
        stations.sign_like(signing_key)
        self.stations = stations

    def close(self) -> None:
        with contextlib.suppress(Exception):
            asyncio.get_running_loop().remove_reader(self.conn.fd)
        self.conn.close()
        if self.stations is not None:
            self.stations.close()
        if self.tlog:
            self.tlog.close()

    # --- receiving ------------------------------------------------------------------
    def subscribe(self, types: Iterable[str] | None = None, sysid: int | None = None,
                  maxsize: int = 64) -> Subscription:
        sub = Subscription(self, types, sysid, maxsize)
        self._subs.append(sub)
        return sub

    def unsubscribe(self, sub: Subscription) -> None:
        with contextlib.suppress(ValueError):
            self._subs.remove(sub)

    def add_listener(self, fn: Callable[[Received], None], on_batch_end: Callable[[], None] | None = None) -> None:
        """A plain callback for every message, called from the reader (keep it short).

        ``on_batch_end`` is called once the messages waiting at a wake-up have all been read:
        the moment to act on the newest of them (after a stall, the older ones are a backlog).
        """
        self._listeners.append(fn)
        if on_batch_end is not None:
            self._batch_listeners.append(on_batch_end)

    async def run_reader(self) -> None:
        """The reader task: wake on readable, drain, fan out. Runs until cancelled."""
        loop = asyncio.get_running_loop()
        readable = asyncio.Event()
        fd = self.conn.fd
        loop.add_reader(fd, readable.set)
        station_fds = self.stations.fds if self.stations is not None else []
        for sfd in station_fds:
            loop.add_reader(sfd, self.from_stations)
        try:
            while True:
                await readable.wait()
                readable.clear()
                self.drain()
                if self.conn.fd != fd:  # tcpin accepted a client: watch its socket
                    loop.remove_reader(fd)
                    fd = self.conn.fd
                    loop.add_reader(fd, readable.set)
        finally:
            loop.remove_reader(fd)
            for sfd in station_fds:
                loop.remove_reader(sfd)

    def from_stations(self) -> None:
        """Route what the ground stations sent to the vehicle (and into the .tlog)."""
        if self.stations is None:
            return
        for msg in self.stations.read():
            frame = self.stations.to_vehicle(msg)
            try:
                self.conn.write(frame)
            except OSError:
                self.stats["station_frames_unsent"] += 1
                continue
            self.stats["station_frames_to_vehicle"] += 1
            if self.tlog:
                self.tlog.write(frame)

    def drain(self, limit: int = 1000) -> None:
        """Read what is waiting (at most ``limit`` messages), then tell the batch listeners."""
        got = 0
        try:
            got = self._read(limit)
        finally:
            if got:
                for end in self._batch_listeners:
                    end()

    def _read(self, limit: int) -> int:
        if self.peers is not None:  # datagrams: each parsed alone, strangers filtered
            msgs = self.peers.read(limit)
            for msg in msgs:
                self._deliver(msg)
            return len(msgs)
        got = 0
        for _ in range(limit):
            try:
                msg = self.conn.recv_msg()
            except (OSError, ValueError, TypeError, IndexError):
                self.stats["bad_data"] += 1
                continue
            if msg is None:
                return got
            kind = msg.get_type()
            if kind == "BAD_DATA" or kind.startswith("UNKNOWN_"):
                count_refusal(self.stats, msg)
                continue
            self._deliver(msg)
            got += 1
        return got

    def _deliver(self, msg) -> None:
        self.stats["rx"] += 1
        if self.tlog:
            self.tlog.write(msg.get_msgbuf())
        if self.stations is not None:
            self.stations.copy(msg.get_msgbuf())
        r = Received(msg, time.monotonic())
        for fn in self._listeners:
            fn(r)
        for sub in self._subs:
            if sub.wants(r):
                sub.offer(r)

    # --- sending --------------------------------------------------------------------
    def _on_send(self, msg, *args, **kwargs) -> None:
        self.stats["tx"] += 1
        if self.tlog:
            self.tlog.write(msg.get_msgbuf())

    def heartbeat(self) -> None:
        self.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE)

    def timesync_answer(self, ts1_ns: int) -> None:
        """TIMESYNC's answer to a request whose ts1 was ``ts1_ns``: our clock in tc1 (ns), its ts1 echoed."""
        self.mav.timesync_send(max(1, time.monotonic_ns()), ts1_ns)


class Commands:
    """COMMAND_LONG; its COMMAND_ACK comes back through the reader like any message."""

    def __init__(self, mav) -> None:
        self._mav = mav

    def send(self, target_system: int, target_component: int, command: int, params, confirmation: int = 0) -> None:
        self._mav.command_long_send(target_system, target_component, command, confirmation, *params)


class Params:
    """Parameters by name: PARAM_REQUEST_READ and PARAM_SET; the answers are PARAM_VALUEs."""

    def __init__(self, mav) -> None:
        self._mav = mav

    def request(self, target_system: int, target_component: int, name: str) -> None:
        self._mav.param_request_read_send(target_system, target_component, name.encode("ascii"), -1)

    def set(self, target_system: int, target_component: int, name: str, value: float) -> None:
        self._mav.param_set_send(target_system, target_component, name.encode("ascii"), float(value),
                                 mavlink.MAV_PARAM_TYPE_REAL32)


class Setpoints:
    """The setpoint messages, in MAVLink's frames (NED, FRD) as the caller converted them."""

    def __init__(self, mav) -> None:
        self._mav = mav

    def velocity_ned(self, target: int, time_boot_ms: int, v_ned_m_s, yaw_rate_ned_rad_s: float,
                     target_component: int = 1) -> None:
        """SET_POSITION_TARGET_LOCAL_NED: velocity plus yaw rate (type_mask 1479)."""
        self._mav.set_position_target_local_ned_send(
            time_boot_ms & 0xFFFFFFFF, target, target_component, mavlink.MAV_FRAME_LOCAL_NED,
            TYPE_MASK_VELOCITY_YAW_RATE, 0.0, 0.0, 0.0, *v_ned_m_s, 0.0, 0.0, 0.0, 0.0, yaw_rate_ned_rad_s)

    def attitude(self, target: int, time_boot_ms: int, q_wxyz, body_yaw_rate_rad_s: float, thrust: float,
                 target_component: int = 1) -> None:
        """SET_ATTITUDE_TARGET, type_mask 0: the quaternion, roll and pitch rates 0,
        the yaw rate as feed-forward, and thrust (0.5 holds altitude on ArduPilot)."""
        self._mav.set_attitude_target_send(time_boot_ms & 0xFFFFFFFF, target, target_component, 0, list(q_wxyz),
                                           0.0, 0.0, body_yaw_rate_rad_s, thrust)


NAN_COVARIANCE_21 = [math.nan] + [0.0] * 20  # "unknown": the autopilot's own noise parameters apply
NAN_COVARIANCE_9 = [math.nan] + [0.0] * 8


class ExternalNav:
    """The vehicle's own position from an external system (motion capture, UWB), in MAVLink's NED as the
    caller converted it: ArduPilot's VISION_POSITION_ESTIMATE (+ VISION_SPEED_ESTIMATE), PX4's ODOMETRY,
    and SET_GPS_GLOBAL_ORIGIN for the estimator's origin."""

    def __init__(self, mav) -> None:
        self._mav = mav

    def vision_position(self, usec: int, p_ned_m, rpy_rad, reset_counter: int) -> None:
        self._mav.vision_position_estimate_send(usec, *p_ned_m, *rpy_rad, NAN_COVARIANCE_21, reset_counter & 0xFF)

    def vision_speed(self, usec: int, v_ned_m_s, reset_counter: int) -> None:
        self._mav.vision_speed_estimate_send(usec, *v_ned_m_s, NAN_COVARIANCE_9, reset_counter & 0xFF)

    def odometry(self, usec: int, p_ned_m, q_wxyz, v_ned_m_s, reset_counter: int) -> None:
        """ODOMETRY in MAV_FRAME_LOCAL_NED (pose and velocity), from a vision system; NaN = not measured."""
        self._mav.odometry_send(usec, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_LOCAL_NED, *p_ned_m,
                                list(q_wxyz), *v_ned_m_s, math.nan, math.nan, math.nan, NAN_COVARIANCE_21,
                                NAN_COVARIANCE_21, reset_counter & 0xFF, mavlink.MAV_ESTIMATOR_TYPE_VISION, 0)

    def origin(self, target: int, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        self._mav.set_gps_global_origin_send(target, round(lat_deg * 1e7), round(lon_deg * 1e7), round(alt_m * 1000))
