"""What the benchmarks share: a process's CPU time, a free loopback port, and a
flight of apf-gcs on a fresh SITL."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
MISSIONS = ("rectangle", "triangle", "circle", "figure_eight")
SITL_ALT_OFFSET_M = {"ardupilot": 0.0, "px4": 2.5}  # PX4's height estimate wanders (its README)


def cpu_s(pid: int) -> float | None:
    """utime + stime of a process, in seconds (from /proc), or None if it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def sitl_missing(kind: str) -> str | None:
    """Why that SITL cannot be flown here (tests/sitl.py says where it looks), or None."""
    from apf_gcs.testing.sitl import ardupilot_binary, px4_start, why_missing

    return None if (ardupilot_binary() if kind == "ardupilot" else px4_start()) is not None else why_missing(kind)


def fly_sitl(kind: str, mission: Path, speedup: int, flags: tuple[str, ...],
             instance: int = 5, log_dir: Path | None = None) -> tuple[dict | None, str, float]:
    """One whole flight of ``mission`` on a cold-booted SITL (tests/sitl.py finds it), PX4's
    lifted by SITL_ALT_OFFSET_M: (summary or None, stderr, wall seconds). The logs are kept in
    ``log_dir`` if given."""
    from apf_gcs.testing.sitl import start

    alt_offset_m = SITL_ALT_OFFSET_M[kind]

    with start(kind, speedup, instance=instance) as sitl, tempfile.TemporaryDirectory() as tmp:
        logs = str(log_dir) if log_dir is not None else tmp
        t0 = time.monotonic()
        r = subprocess.run([sys.executable, "-m", "apf_gcs", "--connect", sitl.connect, "--sysid", str(sitl.sysid),
                            "--mission", str(mission), "--speedup", str(speedup), "--alt-offset", str(alt_offset_m),
                            *flags, "--log-dir", logs, "--quiet", "--json"], capture_output=True, text=True,
                           timeout=600)
        wall = time.monotonic() - t0
    if r.returncode != 0:
        return None, f"exit {r.returncode}: {r.stderr.strip()[:80]}", wall
    return json.loads(r.stdout.strip().splitlines()[-1]), r.stderr, wall
