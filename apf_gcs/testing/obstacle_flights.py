"""Flights with obstacles against a real autopilot, judged on the simulator's truth: how near the
vehicle came to each margin (not only in the estimate apf-gcs flew on), and the tracking away from
the obstacles against the same mission without them."""

from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from apf_gcs.core import frames
from apf_gcs.core.mission import load_mission
from apf_gcs.core.obstacles import ObstacleField
from apf_gcs.core.shapes import translated

from .mocap import truth_of
from .procs import MISSION_DIR, SITL_ALT_OFFSET_M, finish, gcs
from .sitl import TRUTH_MESSAGE, Observer, flown

AWAY_M = 2.5  # "away from the obstacles": the target's clearance beyond this (the field's reach and 1 m)


@dataclass
class ObstacleFlight:
    rc: int = -1
    summary: dict = field(default_factory=dict)
    err: str = ""
    truth_enu_m: list = field(default_factory=list)  # the simulator's position, ENU m about where it started
    truth_clearance_m: float = math.inf  # the truth's smallest clearance in flight (< 0: inside a margin)
    rms_away_m: float = math.nan  # the tracking RMS while the target was AWAY_M clear of every margin


def fly(kind: str, tmp_path: Path, mission: str, speedup: int, instance: int, *flags: str,
        judged_by: str | None = None) -> ObstacleFlight:
    """One flight from a cold boot, the truth followed throughout (flown again at half the speed-up if its
    schedule slipped, as ``sitl.flown`` does). ``judged_by``: the mission whose obstacles the truth and the
    away-RMS are measured against (default: this one's; give the obstacle mission's name to judge a flight of the
    same path without them)."""
    lift = SITL_ALT_OFFSET_M[kind]
    obstacles = tuple(translated(ob, (0.0, 0.0, lift)) for ob in load_mission(judged_by or mission).obstacles)
    field_ = ObstacleField(obstacles)
    out = flown(kind, speedup, instance, lambda sitl: _fly_on(sitl, kind, tmp_path, mission, lift, obstacles,
                                                               field_, flags), observer=True)
    out.rms_away_m = rms_away(tmp_path / f"{mission}.csv", field_, load_mission(mission).start_delay_s)
    return out


def _fly_on(sitl, kind: str, tmp_path: Path, mission: str, lift: float, obstacles: tuple, field_: ObstacleField,
            flags: tuple) -> ObstacleFlight:
    out = ObstacleFlight()
    obs = Observer(sitl.observer_url, sysid=sitl.sysid)
    try:
        obs.wait(lambda o: "HEARTBEAT" in o.last, 30, "a heartbeat")
        obs.request(TRUTH_MESSAGE[kind], 20)
        obs.wait(lambda o: TRUTH_MESSAGE[kind] in o.last, 30, f"the simulator's truth ({TRUTH_MESSAGE[kind]})")
        lat0, lon0, alt0, _ = truth_of(kind, obs.last[TRUTH_MESSAGE[kind]])
        flight = gcs("--connect", sitl.connect, *sitl.failsafe_flags, "--sysid", str(sitl.sysid), "--mission",
                     str(MISSION_DIR / f"{mission}.yaml"), "--speedup", str(sitl.speedup), "--alt-offset", str(lift),
                     *flags, log_dir=tmp_path)
        deadline, last = time.monotonic() + 300 + 1000 / sitl.speedup, None
        while flight.poll() is None:
            assert time.monotonic() < deadline, "the flight did not end"
            m = obs.last[TRUTH_MESSAGE[kind]]
            if m is not last and obs.armed:
                last = m
                lat, lon, alt, _ = truth_of(kind, m)
                p = frames.ned_to_enu(frames.geodetic_to_ned(lat, lon, alt, lat0, lon0, alt0))
                out.truth_enu_m.append(p)
                if obstacles:
                    out.truth_clearance_m = min(out.truth_clearance_m, field_.clearance_m(p))
            time.sleep(0.02)
        out.rc, out.summary, out.err = finish(flight)
    finally:
        obs.close()
    return out


def rms_away(csv_path: Path, field_: ObstacleField, from_s: float) -> float:
    """The tracking RMS over a flight's rows whose target was AWAY_M clear of every margin, from mission
    time ``from_s`` on (the target's start: the metrics' window)."""
    if not csv_path.exists():
        return math.nan
    with csv_path.open() as f:
        rows = list(csv.DictReader(f))
    err = [float(r["error_m"]) for r in rows if float(r["t_s"]) >= from_s and field_.clearance_m(
        (float(r["target_e_m"]), float(r["target_n_m"]), float(r["target_u_m"]))) > AWAY_M]
    return float(np.sqrt(np.mean(np.square(err)))) if err else math.nan
