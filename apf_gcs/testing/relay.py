"""A MAVLink relay that may lose or alter chosen messages: a link that loses exactly what a test needs lost
(or, from the vehicle, says what a test needs said), where the fault proxy (``apf-faultproxy``, UDP) loses at
random. Over TCP (ArduCopter SITL's SERIALn) or UDP (PX4 SITL's offboard link, ``udpin:``):

    with start("ardupilot", 5, 7) as sitl, Relay(sitl.connect, LoseUntil(...)) as relay:
        gcs("--connect", relay.connect, ...)
"""

from __future__ import annotations

import contextlib
import socket
import threading

from apf_gcs.mavlink.dialect import mavlink

from .procs import free_udp_port


class Losses:
    """What the relay loses: ``lose(m)`` for each message toward the vehicle (True: never delivered);
    ``seen(m)`` for each message from it, which may return the bytes to deliver instead (None: as it is).
    ``on``: whether they act; a test may make them off, and switch them on mid-flight."""

    on = True

    def lose(self, m) -> bool:
        return False

    def seen(self, m) -> bytes | None:
        return None


def repacked(m, **fields) -> bytes:
    """A message from the vehicle with some fields changed, packed again as it sent it (its system,
    component and sequence number; MAVLink 2, unsigned)."""
    enc = mavlink.MAVLink(None, srcSystem=m.get_srcSystem(), srcComponent=m.get_srcComponent())
    enc.seq = m.get_seq()
    for name, value in fields.items():
        setattr(m, name, value)
    return bytes(m.pack(enc))


class PositionOffset(Losses):
    """From ``on`` (set by the test) every LOCAL_POSITION_NED from the vehicle reads ``north_m`` further north:
    a step of its estimate that the vehicle never flew (an EKF reset, a glitch), as apf-gcs sees it."""

    def __init__(self, north_m: float) -> None:
        self.north_m, self.on, self.altered = north_m, False, 0
        self.first_ms: int | None = None  # the vehicle time of the first one altered

    def seen(self, m) -> bytes | None:
        if not self.on or m.get_type() != "LOCAL_POSITION_NED":
            return None
        self.altered += 1
        self.first_ms = m.time_boot_ms if self.first_ms is None else self.first_ms
        return repacked(m, x=m.x + self.north_m)


class VisionWithheld(Losses):
    """From ``on`` (set by the test) every external-navigation message toward the vehicle is lost for
    ``hold_ms`` of the vehicle's own time (read from what it sends): a positioning link that stops getting
    through while apf-gcs still has the pose, so that the autopilot's estimate coasts on its IMU."""

    MESSAGES = ("VISION_POSITION_ESTIMATE", "VISION_SPEED_ESTIMATE", "ODOMETRY", "ATT_POS_MOCAP")

    def __init__(self, hold_ms: int) -> None:
        self.hold_ms, self.on, self.lost = hold_ms, False, 0
        self.first_ms: int | None = None  # the vehicle time the first was lost at
        self.last_ms: int | None = None  # ... and the last
        self._vehicle_ms = 0

    def seen(self, m) -> bytes | None:
        self._vehicle_ms = max(self._vehicle_ms, getattr(m, "time_boot_ms", 0) or 0)
        return None

    def lose(self, m) -> bool:
        if not self.on or m.get_type() not in self.MESSAGES:
            return False
        self.first_ms = self._vehicle_ms if self.first_ms is None else self.first_ms
        if self._vehicle_ms - self.first_ms > self.hold_ms:
            return False
        self.lost += 1
        self.last_ms = self._vehicle_ms
        return True


class TakeOffsLostUntilAutoDisarm(Losses):
    """Every MAV_CMD_NAV_TAKEOFF toward the vehicle is lost until it has disarmed itself once after
    arming: a lossy link holding the take-off back past the autopilot's DISARM_DELAY, however fast the
    simulator runs."""

    def __init__(self) -> None:
        self.lost = 0
        self.armed_seen = self.auto_disarmed = False

    def lose(self, m) -> bool:
        if m.get_type() == "COMMAND_LONG" and m.command == mavlink.MAV_CMD_NAV_TAKEOFF and not self.auto_disarmed:
            self.lost += 1
            return True
        return False

    def seen(self, m) -> bytes | None:
        if m.get_type() != "HEARTBEAT" or m.get_srcComponent() != 1:
            return None
        armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        self.auto_disarmed |= self.armed_seen and not armed
        self.armed_seen |= armed
        return None


def filtered(parser, data: bytes, seen, lose) -> bytes:
    """The messages in ``data`` that go on, each as ``seen`` says it (None: as it came), less those ``lose``
    loses; bytes that are no message are dropped, as an autopilot skips them."""
    out = bytearray()
    for m in parser.parse_buffer(data) or ():
        if m.get_type() == "BAD_DATA":
            continue
        instead = seen(m) if seen is not None else None
        if lose is None or not lose(m):
            out += instead if instead is not None else m.get_msgbuf()
    return bytes(out)


def _parser():
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    return parser


def Relay(upstream: str, losses: Losses) -> TcpRelay | UdpRelay:  # noqa: N802 (a factory that reads as the class)
    """The relay for ``upstream``'s kind of link: ``tcp:HOST:PORT`` or ``udpin:HOST:PORT``."""
    kind = upstream.split(":")[0]
    if kind == "tcp":
        return TcpRelay(upstream, losses)
    if kind == "udpin":
        return UdpRelay(upstream, losses)
    raise ValueError(f"a relay takes tcp:HOST:PORT or udpin:HOST:PORT, not {upstream!r}")


class TcpRelay:
    """Listens on 127.0.0.1 (``connect``: the URL to give apf-gcs) and relays one client to ``upstream``
    (``tcp:HOST:PORT``), message by message, both ways, losing what ``losses`` says."""

    def __init__(self, upstream: str, losses: Losses) -> None:
        _, host, port = upstream.split(":")
        self.upstream, self.losses = (host, int(port)), losses
        self._listener = socket.create_server(("127.0.0.1", 0))
        self.connect = f"tcp:127.0.0.1:{self._listener.getsockname()[1]}"
        self._socks: list[socket.socket] = []
        self._thread = threading.Thread(target=self._serve, daemon=True, name="relay")

    def __enter__(self) -> TcpRelay:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        for s in (self._listener, *self._socks):
            with contextlib.suppress(OSError):
                s.shutdown(socket.SHUT_RDWR)
            s.close()
        self._thread.join(2)

    def _serve(self) -> None:
        try:
            client, _ = self._listener.accept()
            vehicle = socket.create_connection(self.upstream, timeout=10)
        except OSError:
            return  # closed before a client came
        vehicle.settimeout(None)
        self._socks += [client, vehicle]
        threading.Thread(target=self._pump, args=(vehicle, client, self.losses.seen, None), daemon=True).start()
        self._pump(client, vehicle, None, self.losses.lose)

    @staticmethod
    def _pump(src: socket.socket, dst: socket.socket, seen, lose) -> None:
        parser = _parser()
        while True:
            try:
                data = src.recv(65536)
            except OSError:
                return
            if not data:
                return
            try:
                dst.sendall(filtered(parser, data, seen, lose))
            except OSError:
                return


class UdpRelay:
    """Takes the place of the program ``udpin:HOST:PORT`` names (PX4 sends its offboard link there) and relays
    each datagram to apf-gcs listening on ``connect`` (``udpin:127.0.0.1:P``), and apf-gcs's back to where the
    vehicle sent from, losing what ``losses`` says. The vehicle's datagrams before apf-gcs listens are lost, as
    they are to a program not yet started."""

    def __init__(self, upstream: str, losses: Losses) -> None:
        _, host, port = upstream.split(":")
        self.losses = losses
        self._vehicle_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._vehicle_side.bind((host, int(port)))
        self._client_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._client_side.bind(("127.0.0.1", 0))
        self._client = ("127.0.0.1", free_udp_port())
        self.connect = f"udpin:{self._client[0]}:{self._client[1]}"
        self._vehicle: tuple[str, int] | None = None
        self._closed = False
        self._threads = [threading.Thread(target=self._from_vehicle, daemon=True, name="relay-up"),
                         threading.Thread(target=self._from_client, daemon=True, name="relay-down")]

    def __enter__(self) -> UdpRelay:
        for t in self._threads:
            t.start()
        return self

    def __exit__(self, *exc) -> None:
        self._closed = True
        for s in (self._vehicle_side, self._client_side):
            with contextlib.suppress(OSError):
                s.shutdown(socket.SHUT_RDWR)
            s.close()
        for t in self._threads:
            t.join(2)

    def _from_vehicle(self) -> None:
        parser = _parser()
        while not self._closed:
            try:
                data, self._vehicle = self._vehicle_side.recvfrom(65536)
                out = filtered(parser, data, self.losses.seen, None)
                if out:
                    self._client_side.sendto(out, self._client)
            except ConnectionRefusedError:
                continue  # apf-gcs not listening yet (or any more): the datagram is lost
            except OSError:
                return

    def _from_client(self) -> None:
        parser = _parser()
        while not self._closed:
            try:
                data, _ = self._client_side.recvfrom(65536)
                out = filtered(parser, data, None, self.losses.lose)
                if out and self._vehicle is not None:
                    self._vehicle_side.sendto(out, self._vehicle)
            except ConnectionRefusedError:
                continue
            except OSError:
                return
