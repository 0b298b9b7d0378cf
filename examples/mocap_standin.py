"""A motion-capture stand-in for trying ``apf-gcs --vehicle-pose`` without a
motion-capture room: it reads a simulator's own truth of the vehicle
(ArduPilot SITL's or apf-sim's SIM_STATE, PX4 SIH's HIL_STATE_QUATERNION) over
a second MAVLink connection and streams it as the vehicle's pose, in the LPS
line format, with the noise, latency and loss a real system has
(apf_gcs.testing.mocap, as the SITL tests use it).

    # apf-sim without GPS, serving two clients on one port
    apf-sim --mavlink udpin:127.0.0.1:14600 --param SIM_GPS_ENABLE=0 &
    python examples/mocap_standin.py --connect udpout:127.0.0.1:14600 --port 5005 &
    apf-gcs --connect udpout:127.0.0.1:14600 --mission missions/circle.yaml --vehicle-pose lps:127.0.0.1:5005

Stop it with Ctrl-C; it prints how many samples it sent and dropped.
"""

from __future__ import annotations

import argparse
import time

from apf_gcs.testing.mocap import MocapStandin
from apf_gcs.testing.sitl import Observer


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", required=True, help="the simulator, a pymavlink connection string")
    ap.add_argument("--sysid", type=int, default=1, help="the vehicle's system id")
    ap.add_argument("--kind", choices=("ardupilot", "px4"), default="ardupilot",
                    help="whose truth: SIM_STATE (ArduPilot SITL, apf-sim) or HIL_STATE_QUATERNION (PX4 SIH)")
    ap.add_argument("--port", type=int, required=True, help="apf-gcs's --vehicle-pose lps: port, on 127.0.0.1")
    ap.add_argument("--speedup", type=float, default=1.0, help="the simulator's speed-up")
    ap.add_argument("--rate", type=float, default=30.0, help="samples per vehicle second")
    ap.add_argument("--noise", type=float, default=0.005, help="std of the position noise, m per axis")
    ap.add_argument("--latency", type=float, default=0.02, help="how late each sample goes out, vehicle s")
    ap.add_argument("--drop", type=float, default=0.0, help="the fraction of samples lost")
    args = ap.parse_args()
    obs = Observer(args.connect, sysid=args.sysid)
    try:
        obs.wait(lambda o: "HEARTBEAT" in o.last, 30, "the simulator's heartbeat")
        standin = MocapStandin(obs, args.kind, args.port, args.speedup, rate_hz=args.rate, noise_m=args.noise,
                               latency_s=args.latency, drop=args.drop)
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass
        standin.close()
        print(f"sent {standin.sent} samples, dropped {standin.dropped}")
    except AssertionError as exc:  # the observer's own wait, with what it waited for
        raise SystemExit(f"mocap_standin: {exc}") from None
    finally:
        obs.close()


if __name__ == "__main__":
    main()
