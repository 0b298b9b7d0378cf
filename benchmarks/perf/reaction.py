"""How fast apf-gcs reacts when its vehicle goes away, in wall seconds (medians of --repeats):

* link lost: a standalone apf-sim killed mid-track; apf-gcs ends with exit 3 (its link
  timeout is 2 s of vehicle time, at least 0.5 s of wall time);
* the bundled simulator dies (SIGKILL): apf-gcs sees its exit at the next tick.

    python benchmarks/perf/reaction.py [--repeats 3] [--speedup 10]

The tests check what happens (exit 3, the logs left); this measures how soon.
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import tempfile
import time
from pathlib import Path

from apf_gcs.testing.procs import MISSION_DIR, finish, free_udp_port, gcs, sim, wait_for_rows


def link_loss(speedup: float) -> float:
    port = free_udp_port()
    with tempfile.TemporaryDirectory() as tmp:
        vehicle = sim("--mavlink", f"udpout:127.0.0.1:{port}", "--speedup", f"{speedup:g}")
        flight = gcs("--connect", f"udpin:127.0.0.1:{port}", "--set-failsafe-params",
                     "--mission", str(MISSION_DIR / "circle.yaml"),
                     "--speedup", f"{speedup:g}", log_dir=Path(tmp))
        wait_for_rows(Path(tmp) / "circle.csv", 20, flight)
        vehicle.kill()
        vehicle.wait()
        t0 = time.monotonic()
        rc, _, _ = finish(flight, timeout_s=60)
        assert rc == 3, rc
        return time.monotonic() - t0


def simulator_death(speedup: float) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        flight = gcs("--mission", str(MISSION_DIR / "circle.yaml"), "--speedup", f"{speedup:g}", log_dir=Path(tmp))
        wait_for_rows(Path(tmp) / "circle.csv", 50, flight)
        with open(f"/proc/{flight.pid}/task/{flight.pid}/children") as f:
            (child,) = [int(p) for p in f.read().split()]
        os.kill(child, signal.SIGKILL)
        t0 = time.monotonic()
        rc, _, _ = finish(flight, timeout_s=30)
        assert rc == 3, rc
        return time.monotonic() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--speedup", type=float, default=10.0)
    a = ap.parse_args()
    print(f"| event (speed-up {a.speedup:g}) | median to exit [s] | runs [s] |")
    print("|---|---:|---|")
    for name, fn in (("apf-sim killed mid-track (link lost)", link_loss),
                     ("the bundled apf-sim killed (SIGKILL)", simulator_death)):
        runs = [fn(a.speedup) for _ in range(a.repeats)]
        print(f"| {name} | {statistics.median(runs):.2f} | {', '.join(f'{r:.2f}' for r in runs)} |")


if __name__ == "__main__":
    main()
