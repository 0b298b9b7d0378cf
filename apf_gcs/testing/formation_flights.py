"""A formation against real autopilots: N cold-booted SITLs of one kind, each at its own home (its own
local frame) and system id, flown by one ``apf-gcs formation``. For the SITL tier and
``benchmarks/studies/formation.py``.

The homes: vehicle 1 at the autopilot's usual home (the mission frame's origin is vehicle 1's own), vehicle
k where slot k is from slot 1 as the mission starts, so every vehicle has the same short way to its slot
and nobody's crosses another's."""

from __future__ import annotations

import contextlib
import csv
import json
import math
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from apf_gcs.core import frames
from apf_gcs.core.formation import slot_point
from apf_gcs.core.mission import load_mission
from apf_gcs.core.obstacles import ObstacleField

from apf_gcs.mavlink.dialect import mavutil

from .mocap import truth_of
from .sitl import TRUTH_MESSAGE, Observer, slipped, start

HOMES = {"ardupilot": (-35.363261, 149.165230, 584.0), "px4": (47.3977432, 8.5455942, 489.4)}


def homes(kind: str, mission: Path,
          offsets_enu_m: list[tuple[float, float]] | None = None) -> list[tuple[float, float, float]]:
    """Each vehicle's home (lat, lon, alt): ``offsets_enu_m`` (east, north m) from the autopilot's usual one,
    or by default where each slot is from slot 1 as the mission starts (the module docstring)."""
    (lat, lon, alt) = HOMES[kind]
    if offsets_enu_m is None:
        traj = load_mission(mission)
        assert traj.formation is not None
        slots, params = traj.formation
        target = traj.at(0.0)[0]
        first = slot_point(target, 0.0, tuple(slots[0]), params.frame)
        points = [slot_point(target, 0.0, tuple(s), params.frame) for s in slots]
        offsets_enu_m = [(e - first[0], n - first[1]) for e, n, _ in points]
    return [frames.ned_to_geodetic((n, e, 0.0), lat, lon, alt) for e, n in offsets_enu_m]


@dataclass
class FormationFlight:
    rc: int = -1
    summary: dict = field(default_factory=dict)
    err: str = ""
    truth_min_separation_m: float = math.inf  # the simulators' own positions: the nearest two, airborne
    truth_samples: int = 0
    # per vehicle, the nearest its truth came to a margin of the mission's obstacles while airborne (m; < 0:
    # inside), in the world frame about vehicle 1's home (ArduCopter's origin is its home; PX4's is within its GPS)
    truth_clearance_m: list[float] = field(default_factory=list)
    # per vehicle, its truth less its estimate (LOCAL_POSITION_NED, received within 30 ms of the truth) in
    # the world frame, (east, north) m, airborne: what its own position was off by (see estimate_error_m)
    truth_less_estimate_m: list[list[tuple[float, float]]] = field(default_factory=list)

    @property
    def truth_min_clearance_m(self) -> float:
        return min(self.truth_clearance_m, default=math.inf)

    def estimate_error_m(self, summary: dict) -> list[tuple[float, float]]:
        """Per vehicle, the horizontal RMS and largest error of its position estimate against the truth,
        m; its local origin placed in the world frame where the formation's summary says it was."""
        origins, out = summary.get("origins_enu_m") or [], []
        for k, samples in enumerate(self.truth_less_estimate_m):
            o = origins[k] if k < len(origins) else None
            d = [math.hypot(e - o[0], n - o[1]) for e, n in samples] if o is not None else []
            out.append((math.sqrt(sum(x * x for x in d) / len(d)), max(d)) if d else (math.nan, math.nan))
        return out


def fly_formation(kind: str, mission: Path, instances: list[int], speedup: int, log_dir: Path,
                  *args: str, timeout_s: float = 600.0, during=None,
                  home_offsets_enu_m: list[tuple[float, float]] | None = None) -> FormationFlight:
    """One formation flight on fresh SITLs, the simulators' truth followed throughout (ArduPilot: an
    observer on each SERIAL0, apf-gcs on SERIAL1; PX4: one observer on the GCS port all instances send to).
    ``during()``: called as the flight goes, every 20 ms (a test's own doings: a feed it stops);
    ``home_offsets_enu_m``: the homes, (east, north) m from vehicle 1's (default: ``homes``')."""
    spots = homes(kind, mission, home_offsets_enu_m)
    if len(spots) != len(instances):
        raise ValueError(f"{mission} has {len(spots)} slots, {len(instances)} instances given")
    out, msg = FormationFlight(), TRUTH_MESSAGE[kind]
    obstacles = ObstacleField(load_mission(mission).obstacles)
    with contextlib.ExitStack() as stack:
        sitls = []
        for k, (inst, home) in enumerate(zip(instances, spots, strict=True)):
            sysid = k + 1 if kind == "ardupilot" else None  # (PX4's: its instance + 1)
            sitls.append(stack.enter_context(start(kind, speedup, inst, observer=True, home=home, sysid=sysid)))
        ids = [s.sysid for s in sitls]
        if kind == "ardupilot":
            observers = [Observer(s.observer_url, sysid=s.sysid) for s in sitls]
        else:
            observers = [Observer(sitls[0].observer_url, sysid=ids[0], also=tuple(ids[1:]))]
        for o in observers:
            stack.callback(o.close)

        def newest(k: int, name: str = msg):
            o = observers[k] if kind == "ardupilot" else observers[0]
            return (o.last if o.sysid == ids[k] else o.others[ids[k]]).get(name)

        def arrived_s(k: int, name: str) -> float:
            return (observers[k] if kind == "ardupilot" else observers[0]).rx_s.get((ids[k], name), -math.inf)

        def airborne(k: int) -> bool:
            o = observers[k] if kind == "ardupilot" else observers[0]
            hb = (o.last if o.sysid == ids[k] else o.others[ids[k]]).get("HEARTBEAT")
            return hb is not None and bool(hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

        connects = [x for s in sitls for x in ("--connect", s.connect)]
        cmd = [sys.executable, "-m", "apf_gcs", "formation", str(mission), *connects, *sitls[0].failsafe_flags,
               "--sysids", ",".join(str(i) for i in ids), "--speedup", str(speedup),
               "--log-dir", str(log_dir), "--quiet", "--json", "--no-record", *args]  # (as testing.procs.gcs flies)
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        clear = [math.inf] * len(ids)
        out.truth_less_estimate_m = [[] for _ in ids]
        requested = time.monotonic() - 10.0
        deadline = time.monotonic() + timeout_s
        while proc.poll() is None:
            if time.monotonic() > deadline:
                proc.kill()
                break
            if time.monotonic() - requested > 5.0:  # (again: a SITL that booted late did not hear the first)
                requested = time.monotonic()
                for k, i in enumerate(ids):
                    for name in (msg, "LOCAL_POSITION_NED"):
                        (observers[k] if kind == "ardupilot" else observers[0]).request(name, 20, sysid=i)
            truth = [newest(k) for k in range(len(ids))]
            if all(t is not None for t in truth) and all(airborne(k) for k in range(len(ids))):
                p = [truth_of(kind, t)[:2] for t in truth]
                near = min(math.hypot(*frames.geodetic_to_ned(a[0], a[1], 0.0, b[0], b[1], 0.0)[:2])
                           for i, a in enumerate(p) for b in p[i + 1:])
                out.truth_min_separation_m = min(out.truth_min_separation_m, near)
                out.truth_samples += 1
                for k, a in enumerate(p):
                    n, e, _ = frames.geodetic_to_ned(a[0], a[1], 0.0, spots[0][0], spots[0][1], 0.0)
                    if obstacles.obstacles:
                        up = 1.5  # the obstacles of these missions are vertical: any height between floor and ceiling
                        clear[k] = min(clear[k], obstacles.clearance_m((e, n, up)))
                    local = newest(k, "LOCAL_POSITION_NED")
                    if local is not None and abs(arrived_s(k, msg) - arrived_s(k, "LOCAL_POSITION_NED")) < 0.03:
                        est_e, est_n = frames.ned_to_enu((local.x, local.y, local.z))[:2]
                        out.truth_less_estimate_m[k].append((e - est_e, n - est_n))
            if during is not None:
                during()
            time.sleep(0.02)
        stdout, out.err = proc.communicate(timeout=30)
        out.truth_clearance_m = clear if obstacles.obstacles else []
        if proc.returncode != 0:  # what each autopilot said and logged, kept beside apf-gcs's logs
            for k, s in enumerate(sitls):
                keep = log_dir / f"sitl-{k + 1}"
                keep.mkdir(parents=True, exist_ok=True)
                shutil.copy(s.log, keep / "sitl.log")
                if s.workdir is not None:
                    for f in s.workdir.rglob("*"):
                        if f.suffix in (".ulg", ".BIN", ".bin") and f.is_file():
                            shutil.copy(f, keep / f.name)
    lines = stdout.strip().splitlines()
    out.rc, out.summary = proc.returncode, (json.loads(lines[-1]) if lines else {})
    return out


def flown_formation(kind: str, mission: Path, instances: list[int], speedup: int, log_dir: Path,
                    *args: str, **kwargs) -> FormationFlight:
    """``fly_formation``, and once more on fresh SITLs at half the speed-up if apf-gcs said a vehicle's schedule
    slipped (exit 14: a loaded machine's late periods, no measurement), saying so, as ``sitl.flown`` does."""
    f = fly_formation(kind, mission, instances, speedup, log_dir, *args, **kwargs)
    if not slipped(f):
        return f
    print(f"{kind} formation at speed-up {speedup}: the machine was too busy (apf-gcs's schedule slipped, exit 14): "
          f"flying again on fresh SITLs at {max(1, speedup // 2)}")
    return fly_formation(kind, mission, instances, max(1, speedup // 2), log_dir / "again", *args, **kwargs)


def tracking_s(csv_path: Path) -> float:
    """The newest mission time of a flight's streamed CSV (0 before it tracks, or before the file is there)."""
    try:
        with csv_path.open() as f:
            rows = list(csv.reader(f))
    except OSError:
        return 0.0
    try:
        return float(rows[-1][0]) if len(rows) > 1 else 0.0
    except (ValueError, IndexError):
        return 0.0  # a row half written


def spread_m(summary: dict) -> float:
    """How far apart the vehicles' origins were (their local frames), m: the frames the hub aligned."""
    o = summary.get("origins_enu_m") or []
    return max((math.dist(a, b) for a in o for b in o if a and b), default=0.0)
