"""A UDP fault-injection proxy for MAVLink links (any datagrams, in fact).

    python -m apf_sim.faultproxy --listen 127.0.0.1:14600 --forward 127.0.0.1:14700 \\
        --loss 0.2 --delay-ms 100 --jitter-ms 50 [--duplicate P] [--reorder P] [--truncate P] [--seed N]

The client (say apf-gcs, ``--connect udpout:127.0.0.1:14600``) sends to the
listening address; the proxy forwards to the server (say ``apf-sim --mavlink
udpin:127.0.0.1:14700``) and carries the answers back to the first client it
heard. Each datagram, in each direction on its own, is:

* lost with probability ``--loss``;
* delayed by ``--delay-ms`` plus a uniform ``±--jitter-ms`` (never below 0),
  which reorders datagrams as a real link does;
* sent twice with probability ``--duplicate``;
* held back behind the next datagram with probability ``--reorder``;
* cut to a random shorter length with probability ``--truncate``.

It prints ``faultproxy: ready LISTEN -> FORWARD`` on stdout once both sockets
are bound (the readiness signal), and one JSON line of counters on stderr when
it stops (SIGINT or SIGTERM).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import random
import signal
import socket
import sys
from collections import Counter
from dataclasses import dataclass

from apf_gcs.core.argtypes import OneLineParser, in_range


@dataclass(frozen=True)
class Faults:
    loss: float = 0.0
    delay_s: float = 0.0
    jitter_s: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    truncate: float = 0.0


class Direction:
    """One way through the proxy: faults applied, then sent on ``sock`` to ``dest()``."""

    def __init__(self, name: str, faults: Faults, rng: random.Random, stats: Counter, sock: socket.socket,
                 dest) -> None:
        self.name, self.faults, self.rng, self.stats, self.sock, self.dest = name, faults, rng, stats, sock, dest
        self.held: bytes | None = None
        self.loop = asyncio.get_running_loop()

    def offer(self, data: bytes) -> None:
        f, rng, n = self.faults, self.rng, self.name
        self.stats[f"{n}_in"] += 1
        if rng.random() < f.loss:
            self.stats[f"{n}_lost"] += 1
            return
        if len(data) > 1 and rng.random() < f.truncate:
            data = data[: rng.randint(1, len(data) - 1)]
            self.stats[f"{n}_truncated"] += 1
        copies = 2 if rng.random() < f.duplicate else 1
        self.stats[f"{n}_duplicated"] += copies - 1
        if self.held is None and rng.random() < f.reorder:
            self.held = data  # goes out after the next one
            self.stats[f"{n}_reordered"] += 1
            return
        out = [data] * copies
        if self.held is not None:
            out.append(self.held)
            self.held = None
        for d in out:
            delay = max(0.0, f.delay_s + rng.uniform(-f.jitter_s, f.jitter_s))
            self.loop.call_later(delay, self._send, d)

    def _send(self, data: bytes) -> None:
        dest = self.dest()
        if dest is None:
            self.stats[f"{self.name}_no_peer"] += 1
            return
        try:
            self.sock.sendto(data, dest)
            self.stats[f"{self.name}_out"] += 1
        except OSError:
            self.stats[f"{self.name}_send_errors"] += 1


def _address(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    return host, int(port)


_probability = in_range(0.0, 1.0)


def _milliseconds(text: str) -> float:
    return in_range(0.0, 60_000.0, "ms")(text) / 1000.0


def parse_args(argv: list[str]) -> argparse.Namespace:
    p = OneLineParser(prog="apf-faultproxy", description="UDP proxy that loses, delays, duplicates, reorders "
                      "and truncates datagrams, each way on its own.")
    p.add_argument("--listen", type=_address, required=True, help="HOST:PORT the client sends to")
    p.add_argument("--forward", type=_address, required=True, help="HOST:PORT of the server")
    p.add_argument("--loss", type=_probability, default=0.0)
    p.add_argument("--delay-ms", type=_milliseconds, default=0.0)
    p.add_argument("--jitter-ms", type=_milliseconds, default=0.0)
    p.add_argument("--duplicate", type=_probability, default=0.0)
    p.add_argument("--reorder", type=_probability, default=0.0)
    p.add_argument("--truncate", type=_probability, default=0.0)
    p.add_argument("--seed", type=int, default=0)
    return p.parse_args(argv)


async def run(args: argparse.Namespace) -> Counter:
    faults = Faults(args.loss, args.delay_ms, args.jitter_ms, args.duplicate, args.reorder, args.truncate)
    rng = random.Random(args.seed)
    stats: Counter[str] = Counter()
    front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        front.bind(args.listen)
        back.bind((args.forward[0], 0))
    except OSError as exc:
        front.close()
        back.close()
        raise SystemExit(f"apf-faultproxy: error: cannot bind {args.listen[0]}:{args.listen[1]}: "
                         f"{exc.strerror or exc}") from None
    for s in (front, back):
        s.setblocking(False)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    client: list[tuple] = []
    up = Direction("up", faults, rng, stats, back, lambda: args.forward)
    down = Direction("down", faults, rng, stats, front, lambda: client[0] if client else None)
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)

    def readable(sock: socket.socket, direction: Direction, from_client: bool) -> None:
        for _ in range(256):
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                stats["recv_errors"] += 1
                return
            if from_client:
                if not client:
                    client.append(addr)
                elif addr != client[0]:
                    stats["strangers"] += 1
                    continue
            direction.offer(data)

    loop.add_reader(front.fileno(), readable, front, up, True)
    loop.add_reader(back.fileno(), readable, back, down, False)
    print(f"faultproxy: ready {args.listen[0]}:{args.listen[1]} -> {args.forward[0]}:{args.forward[1]}",
          flush=True)
    try:
        await stop.wait()
    finally:
        loop.remove_reader(front.fileno())
        loop.remove_reader(back.fileno())
        front.close()
        back.close()
    return stats


def main(argv: list[str] | None = None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    stats = asyncio.run(run(args))
    print(f"apf-faultproxy: stats {json.dumps(dict(stats))}", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
