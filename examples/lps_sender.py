"""An example local-positioning feed for ``apf-gcs --target lps:HOST:PORT``.

It streams a target moving on a circle as JSON lines over UDP, as an
OptiTrack/UWB bridge or a ground robot would: one sample per datagram,
``{"t": s, "x": m, "y": m, "z": m}`` in the mission's local ENU frame, with t
on the sender's clock. ``--speedup`` runs the target's clock faster, to match
a simulator run with the same --speedup. ``--csv`` sends ``t,x,y,z`` instead.
``--mission FILE`` streams a mission's virtual point instead of the circle
(its own start delay applies), and ``--noise SD`` adds Gaussian noise of that
std (m, per axis) to every sample, as a real positioning system has.

    python examples/lps_sender.py --port 15000 --rate 20 --radius 3 --speed 0.7
    python examples/lps_sender.py --port 15000 --mission missions/rectangle.yaml --noise 0.02
"""

from __future__ import annotations

import argparse
import json
import math
import random
import socket
import time


def position(t_s: float, radius_m: float, speed_m_s: float, start_delay_s: float) -> tuple[float, float, float]:
    """A circle about (0.5, 0.5 + r) entered at (0.5, 0.5), counter-clockwise, at 1 m altitude."""
    moving = max(0.0, t_s - start_delay_s)
    theta = -math.pi / 2 + speed_m_s / radius_m * moving
    return (0.5 + radius_m * math.cos(theta), 0.5 + radius_m + radius_m * math.sin(theta), 1.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, default=15000)
    ap.add_argument("--rate", type=float, default=20.0, help="samples per second of the target's clock")
    ap.add_argument("--radius", type=float, default=3.0)
    ap.add_argument("--speed", type=float, default=0.7)
    ap.add_argument("--start-delay", type=float, default=5.0)
    ap.add_argument("--speedup", type=float, default=1.0)
    ap.add_argument("--duration", type=float, default=120.0, help="seconds of the target's clock")
    ap.add_argument("--csv", action="store_true")
    ap.add_argument("--mission", default=None, help="stream this mission's point instead of the circle")
    ap.add_argument("--noise", type=float, default=0.0, help="position noise, std per axis, m")
    ap.add_argument("--seed", type=int, default=0, help="of the noise")
    a = ap.parse_args()
    rng = random.Random(a.seed)
    at = None
    if a.mission:
        from apf_gcs.core.mission import load_mission

        traj = load_mission(a.mission)
        at = traj.at
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    t0 = time.monotonic()
    k = 0
    while True:
        t = k / a.rate
        if t > a.duration:
            break
        wait = t0 + t / a.speedup - time.monotonic()
        if wait > 0:
            time.sleep(wait)
        x, y, z = position(t, a.radius, a.speed, a.start_delay) if at is None else at(t)[0]
        if a.noise > 0:
            x, y, z = (c + rng.gauss(0.0, a.noise) for c in (x, y, z))
        line = f"{t:.4f},{x:.4f},{y:.4f},{z:.4f}" if a.csv else json.dumps({"t": round(t, 4), "x": x, "y": y, "z": z})
        sock.sendto((line + "\n").encode(), (a.host, a.port))
        k += 1


if __name__ == "__main__":
    main()
