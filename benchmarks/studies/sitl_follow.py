"""The preview law against ArduPilot's own Follow mode, side by side on the same
ArduCopter SITL binary, the paper's four missions, one run each.

    python benchmarks/sitl_follow.py [--speedup 10] [--missions circle,rectangle]

Each mission is flown three times, each on a cold-booted SITL:

* **Follow** (FOLLOW mode, 23): after a GUIDED take-off to the target's start
  altitude, this script streams FOLLOW_TARGET from the mission's virtual point,
  one per LOCAL_POSITION_NED the vehicle sends (at 20 Hz of vehicle time),
  carrying position, velocity and acceleration (est_capabilities 0b111), and
  switches to FOLLOW. Follow at its best, as issue 10 measured it:
  FOLL_OFS_X = 0.001 (an all-zero offset is replaced by the gap at entry),
  FOLL_ACCEL_D = 0.1 (this build otherwise ignores the target's altitude
  step), FOLL_ALT_TYPE = 0 (the target's altitude above sea level, which this
  script computes from HOME_POSITION), FOLL_YAW_BEHAVE = 0 (the yaw is left
  alone). The target's acceleration is the central difference of the
  mission's velocity over one sample.
* **preview, attitude** (`--law preview --output attitude`: the multirotor stage);
* **paper, velocity** (`--output velocity`, the paper's law as the SITL tier flies it).

Errors are in the autopilot's own position estimate (LOCAL_POSITION_NED)
against the mission's point, over the metrics window (from 20 s on), as every
flight of apf-gcs measures them.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]

from apf_gcs.testing.procs import MISSION_DIR, MISSION_NAMES, fly_sitl, sitl_missing  # noqa: E402

from apf_gcs.core import frames  # noqa: E402
from apf_gcs.core.mission import load_mission  # noqa: E402

FOLLOW_MODE = 23
GUIDED_MODE = 4
LEAD_SYSID = 42  # the FOLLOW_TARGET sender: this script
FOLLOW_PARAMS = {"FOLL_ENABLE": 1, "FOLL_SYSID": LEAD_SYSID, "FOLL_OFS_X": 0.001, "FOLL_OFS_Y": 0.0,
                 "FOLL_OFS_Z": 0.0, "FOLL_OFS_TYPE": 0, "FOLL_ALT_TYPE": 0, "FOLL_ACCEL_D": 0.1,
                 "FOLL_YAW_BEHAVE": 0}


class Timeout(Exception):
    pass


class FollowFlight:
    """One Follow flight over pymavlink, every wait bounded (wall seconds)."""

    def __init__(self, url: str, sysid: int) -> None:
        from apf_gcs.mavlink.dialect import mavutil

        self.mavutil = mavutil
        self.m = mavutil.mavlink_connection(url, source_system=LEAD_SYSID, source_component=1,
                                            dialect="ardupilotmega")
        self.sysid = sysid
        self.mav = self.m.mav
        self._hb = 0.0

    def recv(self, types, timeout_s: float):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.heartbeat()
            msg = self.m.recv_match(type=types, blocking=True, timeout=0.05)
            if msg is not None and msg.get_srcSystem() == self.sysid:
                return msg
        raise Timeout(f"no {types} within {timeout_s} s")

    def heartbeat(self) -> None:
        if time.monotonic() - self._hb > 0.2:
            self._hb = time.monotonic()
            self.mav.heartbeat_send(self.mavutil.mavlink.MAV_TYPE_GCS, self.mavutil.mavlink.MAV_AUTOPILOT_INVALID,
                                    0, 0, 0)

    def command(self, cmd: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.mav.command_long_send(self.sysid, 1, cmd, 0, *p)

    def set_param(self, name: str, value: float, timeout_s: float = 20.0) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.mav.param_set_send(self.sysid, 1, name.encode(), float(value),
                                    self.mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
            try:
                msg = self.recv("PARAM_VALUE", 1.0)
            except Timeout:
                continue
            if msg.param_id == name and abs(msg.param_value - value) < 1e-4:
                return
        raise Timeout(f"{name} was not set to {value}")

    def mode(self, custom_mode: int, timeout_s: float = 20.0) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.command(self.mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1, custom_mode)
            hb = self.recv("HEARTBEAT", 1.0)
            if hb.custom_mode == custom_mode:
                return
        raise Timeout(f"mode {custom_mode} was not entered")


def _global(home, local_enu):
    """The ENU point about home (HOME_POSITION: its global fix and its local x, y, z, NED) as
    FOLLOW_TARGET carries it: lat, lon (1e-7 deg) and altitude above sea level (m)."""
    offset_ned = frames.enu_to_ned(tuple(p - h for p, h in zip(local_enu, frames.ned_to_enu((home.x, home.y, home.z)),
                                                                strict=True)))
    lat, lon, alt = frames.ned_to_geodetic(offset_ned, home.latitude * 1e-7, home.longitude * 1e-7,
                                           home.altitude / 1000.0)
    return int(round(lat * 1e7)), int(round(lon * 1e7)), alt


def fly_follow(url: str, sysid: int, mission: Path, takeoff_alt_m: float) -> dict:
    """Boot to FOLLOW and fly the mission: the metrics of its window."""
    from apf_gcs.core.metrics import Metrics

    traj = load_mission(mission)
    f = FollowFlight(url, sysid)
    mav = f.mavutil.mavlink
    f.recv("HEARTBEAT", 60)
    for name, hz in (("LOCAL_POSITION_NED", 20), ("HOME_POSITION", 1), ("GLOBAL_POSITION_INT", 5)):
        f.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, getattr(mav, f"MAVLINK_MSG_ID_{name}"), 1e6 / hz)
    for name, value in FOLLOW_PARAMS.items():
        f.set_param(name, value)
    home = f.recv("HOME_POSITION", 120)
    deadline = time.monotonic() + 120
    while True:  # GUIDED (the boot's end may revert it), then armed once the pre-arm checks pass
        if time.monotonic() > deadline:
            raise Timeout("not armed in GUIDED within 120 s")
        f.mode(GUIDED_MODE, 120)
        f.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        hb = f.recv("HEARTBEAT", 2.0)
        if hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED and hb.custom_mode == GUIDED_MODE:
            break
    f.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, takeoff_alt_m)
    deadline = time.monotonic() + 60
    while -f.recv("LOCAL_POSITION_NED", 10).z < 0.8 * takeoff_alt_m:
        if time.monotonic() > deadline:
            raise Timeout("the take-off did not climb within 60 s")
    rows, t0_ms = [], None
    mode_asked = False
    end_wall = time.monotonic() + traj.duration_s + 120
    while time.monotonic() < end_wall:
        lp = f.recv("LOCAL_POSITION_NED", 10)
        t0_ms = lp.time_boot_ms if t0_ms is None else t0_ms
        t = (lp.time_boot_ms - t0_ms) / 1000.0
        if t > traj.duration_s:
            break
        p, v = traj.at(t)
        ahead, back = traj.at(t + 0.05)[1], traj.at(t - 0.05)[1] if t >= 0.05 else v
        acc = tuple((a - b) / 0.1 for a, b in zip(ahead, back, strict=True))
        lat, lon, alt = _global(home, p)
        f.mav.follow_target_send(lp.time_boot_ms, 0b111, lat, lon, alt, list(frames.enu_to_ned(v)),
                                 list(frames.enu_to_ned(acc)), [1, 0, 0, 0], [0, 0, 0], [0, 0, 0], 0)
        if not mode_asked:
            f.command(mav.MAV_CMD_DO_SET_MODE, 1, FOLLOW_MODE)
            mode_asked = True
        drone = frames.ned_to_enu((lp.x, lp.y, lp.z))
        rows.append((t, *p, *drone))
    hb = f.recv("HEARTBEAT", 5)
    if hb.custom_mode != FOLLOW_MODE:
        raise Timeout(f"the vehicle left FOLLOW (mode {hb.custom_mode})")
    a = np.asarray(rows)
    win = a[a[:, 0] >= traj.start_delay_s]
    d = win[:, 4:7] - win[:, 1:4]
    m = Metrics.of(np.linalg.norm(d, axis=1), np.hypot(d[:, 0], d[:, 1]), d[:, 2],
                   float(win[-1, 0] - win[0, 0]), len(a))
    f.m.close()
    return m.as_dict()


def follow_on_fresh_sitl(mission: Path, speedup: int, instance: int = 5) -> tuple[dict | None, str]:
    from apf_gcs.testing.sitl import start

    with start("ardupilot", speedup, instance=instance) as sitl:
        try:
            return fly_follow(sitl.connect, sitl.sysid, mission, load_mission(mission).at(0.0)[0][2]), ""
        except Timeout as exc:
            return None, str(exc)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--speedup", type=int, default=10)
    ap.add_argument("--missions", default=",".join(MISSION_NAMES))
    a = ap.parse_args()
    if (missing := sitl_missing("ardupilot")) is not None:
        print(f"ArduCopter SITL: {missing}")
        return
    print("| mission | Follow RMS [m] | preview (attitude) RMS [m] | preview / Follow | paper (velocity) RMS [m] "
          "| Follow max horiz. [m] | preview max horiz. [m] | paper max horiz. [m] |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for mission in a.missions.split(","):
        path = MISSION_DIR / f"{mission}.yaml"
        follow, ferr = follow_on_fresh_sitl(path, a.speedup)
        preview, perr, _ = fly_sitl("ardupilot", path, a.speedup, ("--law", "preview", "--output", "attitude"))
        paper, verr, _ = fly_sitl("ardupilot", path, a.speedup, ("--paper",))
        cells = []
        for r, err in ((follow, ferr), (preview, perr), (paper, verr)):
            cells.append(f"{r['rms_error_m']:.3f}" if r else f"failed: {err[:60]}")
        ratio = f"{preview['rms_error_m'] / follow['rms_error_m']:.2f}" if follow and preview else ""
        maxes = [f"{r['max_horizontal_error_m']:.3f}" if r else "" for r in (follow, preview, paper)]
        print(f"| {mission} | {cells[0]} | {cells[1]} | {ratio} | {cells[2]} | {' | '.join(maxes)} |", flush=True)


if __name__ == "__main__":
    main()
