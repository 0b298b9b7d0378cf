"""Ground stations that watch a flight (``--out URL``, repeatable), as MAVProxy's
``--out`` does: everything the vehicle sends is copied to each station, and
what a station sends is routed to the vehicle. QGroundControl or MAVProxy can
then watch a flight and take it over (a mode change ends apf-gcs's session as
a takeover, exit 5).

Both ends use it: apf-gcs between the vehicle and the stations, and apf-sim,
which copies its own telemetry out and obeys the stations as it obeys its
main link.

* A station's connection is a pymavlink connection string (``udpout:`` to a
  station listening, as QGroundControl does on 14550; ``udpin:`` for a station
  that connects; ``tcp:`` / ``tcpin:``), checked as ``--connect`` is.
* Frames go out byte for byte, signatures included. What a station sends is
  parsed (bad bytes are counted, never forwarded) and passed on with the
  station's own system and component ids. When the vehicle's link is signed,
  ``Stations.to_vehicle`` signs it on with the link's key, so a station that
  can reach an ``--out`` address can command the vehicle: give addresses you
  trust.
* A station that is gone, slow or unreachable costs a counter, never the
  flight: sending never blocks and never raises.
"""

from __future__ import annotations

import contextlib
from collections import Counter
from collections.abc import Iterable
from typing import Any

from apf_gcs.core.argtypes import connection_string
from apf_gcs.core.errors import ConfigError

from .dialect import connect, mavlink
from .peers import enable_signing
FORWARD_LINK_ID = 1  # the signing link id of frames signed on for a station (the flight's own use 0)
MAX_STATIONS = 8


class Stations:
    """The stations of ``--out``: copy frames to them, read what they send."""

    def __init__(self, conns: list[Any], urls: list[str]) -> None:
        self.conns = conns
        self.urls = urls
        self.stats: Counter[str] = Counter()
        self._signer: Any = None  # a MAVLink packer signing with the vehicle link's key, if it is signed

    @classmethod
    def open(cls, urls: Iterable[str], flag: str = "--out") -> Stations:
        """Open every station's connection; a bad or unusable one is a one-line ConfigError."""
        urls = list(urls)
        if len(urls) > MAX_STATIONS:
            raise ConfigError(f"{flag}: at most {MAX_STATIONS} stations, got {len(urls)}")
        conns: list[Any] = []
        try:
            for url in urls:
                try:
                    url = connection_string(url)
                except ValueError as exc:
                    raise ConfigError(f"{flag} {exc}") from None
                if not url.startswith(("udp", "tcp")):
                    raise ConfigError(f"{flag} {url}: a station is reached over UDP or TCP (udpout:HOST:PORT, "
                                      f"udpin:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT)")
                try:
                    conn = connect(url, autoreconnect=True, retries=0)
                except OSError as exc:
                    raise ConfigError(f"{flag} {url}: cannot open: {exc.strerror or exc}") from None
                except (ValueError, OverflowError) as exc:
                    raise ConfigError(f"{flag} {url}: cannot open: {exc}") from None
                conn.mav.robust_parsing = True  # bad bytes become BAD_DATA, never an exception
                conn.first_byte = False
                conns.append(conn)
        except ConfigError:
            for conn in conns:
                conn.close()
            raise
        return cls(conns, urls)

    def sign_like(self, key: bytes | None) -> None:
        """Frames a station sends are signed on with ``key`` (the vehicle link's)."""
        if key is None:
            self._signer = None
            return
        self._signer = mavlink.MAVLink(None)
        enable_signing(self._signer, key, link_id=FORWARD_LINK_ID)

    @property
    def fds(self) -> list[int]:
        return [c.fd for c in self.conns if getattr(c, "fd", None) is not None]

    def copy(self, frame: bytes) -> None:
        """Send one frame to every station; a failure is counted."""
        for conn in self.conns:
            try:
                conn.write(frame)
            except OSError:
                self.stats["station_send_errors"] += 1
        self.stats["to_stations"] += 1

    def read(self, limit: int = 1000) -> list[Any]:
        """The messages the stations have sent (bad data counted, not returned)."""
        out: list[Any] = []
        for conn in self.conns:
            for _ in range(limit):
                try:
                    msg = conn.recv_msg()
                except (OSError, ValueError, TypeError, IndexError):
                    self.stats["station_bad_data"] += 1
                    continue
                if msg is None:
                    break
                if msg.get_type() == "BAD_DATA" or msg.get_type().startswith("UNKNOWN_"):
                    self.stats["station_bad_data"] += 1
                    continue
                self.stats["from_stations"] += 1
                out.append(msg)
        return out

    def to_vehicle(self, msg) -> bytes:
        """A station's message as the frame to send to the vehicle: its own bytes, or,
        on a signed link, the same message (its ids and sequence kept) signed on."""
        if self._signer is None:
            return bytes(msg.get_msgbuf())
        s = self._signer
        s.srcSystem, s.srcComponent, s.seq = msg.get_srcSystem(), msg.get_srcComponent(), msg.get_seq()
        return bytes(msg.pack(s))

    def close(self) -> None:
        for conn in self.conns:
            with contextlib.suppress(Exception):
                conn.close()
