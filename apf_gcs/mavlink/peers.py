"""MAVLink over a datagram socket, as both ends need it (apf-gcs's link and
apf-sim's bridge): one parser per sender, a socket pinned to its peer, and
MAVLink 2 signing.

pymavlink's UDP connection keeps one stream parser for every sender and makes
each sender a client that gets everything sent. Here instead:

* **Each datagram is parsed alone.** A pinned peer has a parser of its own
  (its signing streams persist); anyone else's datagram goes through a scratch
  parser that is emptied before and after. A truncated frame costs only its
  own datagram, never the next sender's frames.
* **Pinning.** The first peer whose datagram holds a valid frame from a wanted
  system id owns that id. Frames of a pinned id from any other address are
  dropped and counted, and so is everything from a stranger once every wanted
  id has its peer. When one peer owns them all, the socket is ``connect()``-ed
  to it: from then on the kernel drops strangers' datagrams (they cost no
  CPU), and only that peer is sent to. With no wanted ids (a vehicle serving
  ground stations), each system id is owned by the first peer that speaks for
  it, up to ``max_peers`` peers, and only those peers are sent to.
  A ``udpout:`` socket is connected to its destination from the start.
* **Signing** (``signing_key``): outgoing frames are signed; unsigned frames,
  MAVLink 1 frames and bad signatures are dropped and counted.
"""

from __future__ import annotations

import hashlib
import socket
import time
from collections import Counter
from pathlib import Path
from typing import Any

from apf_gcs.core.errors import ConfigError

from .dialect import mavlink
MAX_DATAGRAM_BYTES = 65535
KEY_BYTES = 32
EPOCH_2015_S = 1420070400  # MAVLink signing timestamps count 10 us from 2015-01-01


def signing_key(spec: str) -> bytes:
    """A 32-byte MAVLink 2 signing key from ``--signing-key``.

    ``FILE`` holds the 32 raw bytes or 64 hex digits (``head -c 32 /dev/urandom > key``);
    ``passphrase:TEXT`` is hashed with SHA-256, as MAVProxy's ``signing setup`` does.
    """
    if spec.startswith("passphrase:"):
        text = spec[len("passphrase:"):]
        if not text:
            raise ConfigError("--signing-key passphrase: is empty")
        return hashlib.sha256(text.encode("utf-8")).digest()
    path = Path(spec)
    try:
        if not path.is_file():
            raise ConfigError(f"--signing-key {spec}: not a regular file (or give passphrase:TEXT)")
        raw = path.read_bytes()[: 4 * KEY_BYTES + 2]
    except OSError as exc:
        raise ConfigError(f"--signing-key {spec}: {exc.strerror or exc}") from None
    if len(raw) == KEY_BYTES:
        return raw
    digits = raw.strip()
    if len(digits) == 2 * KEY_BYTES:
        try:
            return bytes.fromhex(digits.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    raise ConfigError(f"--signing-key {spec}: expected 32 raw bytes or 64 hex digits, got {len(raw)} bytes")


def signing_timestamp_now() -> int:
    return int(max(0.0, time.time() - EPOCH_2015_S) * 100_000)


def enable_signing(mav, key: bytes, link_id: int = 0, signing=None) -> None:
    """Sign what ``mav`` sends and accept only well-signed frames (optionally sharing ``signing``)."""
    if signing is not None:
        mav.signing = signing
        return
    s = mav.signing
    s.secret_key, s.sign_outgoing, s.link_id = key, True, link_id
    s.allow_unsigned_callback = None  # unsigned (and MAVLink 1) frames raise "Invalid signature"
    s.timestamp = max(s.timestamp, signing_timestamp_now())
    guard_replay_window(mav)


def guard_replay_window(parser) -> None:
    """Only a good signature moves a stream's timestamp.

    pymavlink records a frame's timestamp for its stream before it checks the
    signature, so one forged frame with a far-future timestamp would make every
    real frame of that stream "too old" from then on. Here a failed check puts the
    stream's timestamp back.
    """
    check = parser.check_signature

    def checked(msgbuf, src_system: int, src_component: int) -> bool:
        streams = parser.signing.stream_timestamps
        key = (msgbuf[-13], src_system, src_component)
        before = streams.get(key)
        ok = check(msgbuf, src_system, src_component)
        if not ok:
            if before is None:
                streams.pop(key, None)
            else:
                streams[key] = before
        return ok

    parser.check_signature = checked


def count_refusal(stats: Counter, msg) -> None:
    """Count a frame that pymavlink gave up on (BAD_DATA), or one of an unknown id.

    A refused signature is also counted by the system id its header claims
    (``rejected_signature_from_<sysid>``): a router forwarding another ground
    station's unsigned frames is then told apart from a vehicle with another key.
    """
    kind = msg.get_type()
    reason = str(getattr(msg, "reason", ""))
    if kind.startswith("UNKNOWN_") or "unknown MAVLink message ID" in reason:
        stats["unknown_msgid"] += 1
    elif "signature" in reason:
        stats["rejected_signature"] += 1
        raw = bytes(getattr(msg, "data", b"")[:6])
        if len(raw) == 6:
            stats[f"rejected_signature_from_{raw[5] if raw[0] == 0xFD else raw[3]}"] += 1
    else:
        stats["bad_data"] += 1


class DatagramPeers:
    """The reading side of one pymavlink UDP connection (``udpin:``, ``udp:``, ``udpout:``)."""

    def __init__(self, conn, wanted_sysids: set[int] | None = None, max_peers: int = 4) -> None:
        self.conn = conn
        self.sock: socket.socket = conn.port
        self.listening = bool(conn.udp_server)
        self.wanted = set(wanted_sysids) if wanted_sysids else None
        self.owner: dict[int, tuple] = {}  # sysid -> the address that owns it
        self.max_peers = max_peers
        self.parsers: dict[tuple, Any] = {}
        self.scratch = self._parser()
        self.connected = False
        self.stats: Counter[str] = Counter()
        if not self.listening:  # udpout: only the peer we send to may speak
            self._connect(conn.destination_addr)

    def want(self, sysid: int) -> None:
        """One more system id to pin (a MAVLink target on the same socket)."""
        if self.wanted is not None:
            self.wanted.add(sysid)

    def _parser(self):
        p = mavlink.MAVLink(None, self.conn.mav.srcSystem, self.conn.mav.srcComponent)
        p.robust_parsing = True
        p.signing = self.conn.mav.signing  # one signing state: keys, streams, and the send timestamp follow
        guard_replay_window(p)
        return p

    @staticmethod
    def _empty(p) -> None:
        p.buf, p.buf_index, p.expected_length, p.have_prefix_error = bytearray(), 0, mavlink.HEADER_LEN_V1 + 2, False

    def _connect(self, addr: tuple) -> None:
        try:
            self.sock.connect(addr)
        except OSError:
            self.stats["connect_failed"] += 1
            return
        self.connected = True
        if self.listening:
            self.conn.clients = {addr}  # pymavlink's server sends to its clients: only the peer

    @property
    def complete(self) -> bool:
        """Every wanted id has its peer (with none wanted: the peers are as many as allowed)."""
        if self.wanted is None:
            return len(self.parsers) >= self.max_peers
        return self.wanted <= set(self.owner)

    def read(self, limit: int) -> list:
        """The messages of every datagram waiting (at most ``limit`` datagrams)."""
        out: list = []
        for _ in range(limit):
            try:
                data, addr = self.sock.recvfrom(MAX_DATAGRAM_BYTES)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # ECONNREFUSED after a send to a closed port, and the like
                self.stats["socket_errors"] += 1
                break
            out += self.datagram(data, addr)
        return out

    def datagram(self, data: bytes, addr: tuple) -> list:
        """One datagram's accepted messages; what is refused is counted (every datagram adds to
        ``frames``, a refusal's count, or ``datagrams_without_frames``)."""
        self.stats["datagrams"] += 1
        parser = self.parsers.get(addr)
        if parser is None and self.complete:
            self.stats["ignored_stranger_datagrams"] += 1
            return []
        p = parser if parser is not None else self.scratch
        self._empty(p)
        try:
            msgs = p.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - pymavlink's decoders raise many kinds on crafted input
            self.stats["bad_data"] += 1
            msgs = []
        leftover = len(p.buf) - p.buf_index
        if leftover:
            self.stats["truncated_frames"] += 1
        self._empty(p)
        out: list = []
        if not msgs and not leftover:
            self.stats["datagrams_without_frames"] += 1
        for m in msgs:
            kind = m.get_type()
            if kind == "BAD_DATA" or kind.startswith("UNKNOWN_"):
                count_refusal(self.stats, m)
                continue
            if m.get_msgbuf()[:1] == b"\xfe":
                self.stats["mavlink1_frames"] += 1
            if self._admit(m.get_srcSystem(), addr):
                out.append(m)
                self.stats["frames"] += 1
            else:
                self.stats["ignored_foreign_frames"] += 1
        return out

    def _admit(self, sysid: int, addr: tuple) -> bool:
        owner = self.owner.get(sysid)
        if owner is not None:
            return owner == addr
        if self.wanted is not None and sysid not in self.wanted:
            return addr in self.parsers  # a pinned peer's other systems pass (a gimbal, a companion)
        if addr not in self.parsers and self.complete:
            return False
        self.owner[sysid] = addr
        self._pin(addr)
        if (self.wanted is not None and self.complete and len(set(self.owner.values())) == 1
                and not self.connected):
            self._connect(addr)
        return True

    def _pin(self, addr: tuple) -> None:
        if addr not in self.parsers:
            self.parsers[addr] = self._parser()
            self.stats["peers_pinned"] += 1
        if self.listening and not self.connected:
            self.conn.clients = set(self.parsers)  # only pinned peers are sent to
