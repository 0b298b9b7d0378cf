"""Never a fly-away, on the real autopilots and in their simulators' truth: apf-gcs stopped for a wall second
mid-corner in attitude output, and a 20 m step of the position estimate that the vehicle never flew."""

from __future__ import annotations

import math
import os
import signal
import time

import numpy as np
import pytest

from apf_gcs.core.frames import geodetic_to_ned
from apf_gcs.core.mission import load_mission
from apf_gcs.testing.procs import MISSION_DIR, finish, gcs
from apf_gcs.testing.relay import PositionOffset, Relay
from apf_gcs.testing.sitl import TRUTH_MESSAGE, Observer, start

pytestmark = [pytest.mark.sitl, pytest.mark.integration]

ALT_OFFSET = {"ardupilot": 0.0, "px4": 2.5}
MAX_SPEED = 1.5  # --max-speed: the rectangle flies 0.7 m/s


class TruthLog:
    """The simulator's own position (ENU m about where it was first seen) and horizontal speed, sampled with
    the vehicle time of the newest LOCAL_POSITION_NED the observer has."""

    def __init__(self, obs: Observer, kind: str) -> None:
        self.obs, self.kind = obs, kind
        self.home: tuple[float, float] | None = None
        self.rows: list[tuple[int, float, float, float]] = []  # (time_boot_ms, east m, north m, speed m/s)
        obs.wait(lambda o: "HEARTBEAT" in o.last, 60, "a heartbeat")  # (a udpin: link sends once it has heard)

        def asked(o) -> bool:
            o.request(TRUTH_MESSAGE[kind], 50)
            time.sleep(0.2)
            return TRUTH_MESSAGE[kind] in o.last
        obs.wait(asked, 60, "the simulator's truth")
        self.sample()  # where it booted: the truth's origin

    def sample(self) -> tuple[float, float, float]:
        m = self.obs.last[TRUTH_MESSAGE[self.kind]]
        if self.kind == "px4":  # HIL_STATE_QUATERNION: degE7, cm/s
            lat, lon, speed = m.lat / 1e7, m.lon / 1e7, math.hypot(m.vx, m.vy) / 100.0
        else:  # SIM_STATE: degrees (or its degE7 extension), m/s
            lat, lon = (m.lat_int / 1e7, m.lon_int / 1e7) if getattr(m, "lat_int", 0) else (m.lat, m.lon)
            speed = math.hypot(m.vn, m.ve)
        if self.home is None:
            self.home = (lat, lon)
        n, e, _ = geodetic_to_ned(lat, lon, 0.0, self.home[0], self.home[1], 0.0)
        return e, n, speed

    def record(self, until, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not until():
            assert time.monotonic() < deadline, f"not within {timeout_s} s"
            e, n, speed = self.sample()
            if "LOCAL_POSITION_NED" in self.obs.last:  # (it flows once the estimator has an origin)
                self.rows.append((self.obs.last["LOCAL_POSITION_NED"].time_boot_ms, e, n, speed))
            else:
                self.obs.request("LOCAL_POSITION_NED", 20)
            time.sleep(0.01)

    def between(self, t0_ms: float, t1_ms: float) -> np.ndarray:
        a = np.array(self.rows, dtype=float)
        return a[(a[:, 0] >= t0_ms) & (a[:, 0] <= t1_ms)]


def off_track_m(truth: np.ndarray, csv_path, mission: str, t0_ms: float, t1_ms: float) -> np.ndarray:
    """The truth's horizontal distance from its track from vehicle time t0 to t1: from the nearest point of the
    mission's path, carried into the truth by the estimate's own bias (truth less estimate at the same vehicle
    time, over the 3 s before t0, from the flight's CSV: ArduPilot's is 0.02-0.03 m, PX4 SIH's 0.3-0.5 m; the
    vehicle flies its estimate)."""
    log = np.genfromtxt(csv_path, delimiter=",", names=True)
    t = log["vehicle_time_ms"]
    calm = truth[(truth[:, 0] >= t0_ms - 3000.0) & (truth[:, 0] < t0_ms)]
    bias_e = np.mean(calm[:, 1] - np.interp(calm[:, 0], t, log["drone_e_m"]))
    bias_n = np.mean(calm[:, 2] - np.interp(calm[:, 0], t, log["drone_n_m"]))
    traj = load_mission(MISSION_DIR / f"{mission}.yaml")
    path = np.array([traj.at(s)[0][:2] for s in np.arange(0.0, traj.duration_s, 0.05)]) + (bias_e, bias_n)
    w = truth[(truth[:, 0] >= t0_ms) & (truth[:, 0] <= t1_ms)]
    return np.hypot(w[:, None, 1] - path[None, :, 0], w[:, None, 2] - path[None, :, 1]).min(axis=1)


@pytest.mark.parametrize("kind", ["ardupilot", "px4"])
def test_a_wall_second_stall_of_apf_gcs_mid_corner_in_attitude_output_is_no_fly_away(tmp_path, kind, need_sitl):
    # speed-up 2: the stall is 2 s of vehicle time. --set-failsafe-params: the setpoint timeout is 0.5 s of
    # wall time (GUID_TIMEOUT, COM_OF_LOSS_T 1 s of vehicle time), so the held tilt lasts no longer than that
    need_sitl(kind)
    speedup = 2
    # the rectangle with its target waiting 5 s, not 20, at the start: the first corner comes at 13.6 s of the
    # track, and the preview law turns into it from 12.8 s
    mission = tmp_path / "rectangle.yaml"
    mission.write_text((MISSION_DIR / "rectangle.yaml").read_text().replace("start_delay_s: 20", "start_delay_s: 5"))
    with start(kind, speedup, instance=6, observer=True) as sitl:
        obs = Observer(sitl.observer_url, sysid=sitl.sysid)
        try:
            truth = TruthLog(obs, kind)
            flight = gcs("--connect", sitl.connect, "--set-failsafe-params", "--sysid", str(sitl.sysid),
                         "--mission", str(mission), "--speedup", str(speedup),
                         "--alt-offset", str(ALT_OFFSET[kind]), "--max-speed", str(MAX_SPEED), "--duration", "21",
                         log_dir=tmp_path / "flight")
            csv = tmp_path / "flight" / "rectangle.csv"
            truth.record(lambda: csv.exists() or flight.poll() is not None, 240)
            # stopped at 12 s of the track (a row each 50 ms), 0.8 s before the turn into the corner
            truth.record(lambda: csv.read_text().count("\n") > 240 or flight.poll() is not None, 120)
            stopped_ms = obs.last["LOCAL_POSITION_NED"].time_boot_ms
            os.kill(flight.pid, signal.SIGSTOP)
            t_stop = time.monotonic()
            truth.record(lambda: time.monotonic() - t_stop >= 1.0, 10)
            os.kill(flight.pid, signal.SIGCONT)
            truth.record(lambda: flight.poll() is not None, 240)
            rc, summary, err = finish(flight, timeout_s=30)
        finally:
            obs.close()
    end_ms = stopped_ms + 1000.0 * (speedup * 1.0 + 3.0)  # the stall and 3 s after
    rows = truth.between(0, math.inf)
    off = off_track_m(rows, csv, "rectangle", stopped_ms, end_ms)
    assert len(off) > 50
    fastest, off_track = rows[:, 3].max(), off.max()
    print(f"{kind}: truth fastest {fastest:.2f} m/s, farthest from the track {off_track:.2f} m in the stall's "
          f"window; exit {rc}, {summary.get('end_reason')}, schedule {summary.get('schedule')}")
    assert fastest <= MAX_SPEED + 0.5, fastest
    assert off_track <= 2.0, off_track
    if kind == "ardupilot":  # GUID_TIMEOUT levelled it; apf-gcs braked, tracked on, and said the run slipped
        assert rc == 14 and summary["end_reason"] == "schedule slipped", err
        assert summary["schedule"]["stalls"] >= 1 and summary["schedule"]["stall_brakes"] >= 1
    else:  # PX4's offboard loss (COM_OF_LOSS_T, set to 0.5 s of wall time) took it: a takeover, exit 5, said by
        # the mode it left or by its own failsafe's STATUSTEXT, whichever came first
        assert rc == 5 and ("the vehicle left OFFBOARD" in err or "Failsafe activated" in err), err


def test_a_20_m_step_of_the_estimate_is_braked_in_place_re_referenced_and_flown_on(tmp_path, need_sitl):
    need_sitl("ardupilot")
    # speed-up 3: the relay's bursts (below) are vehicle time at the last tilt, scaled by the speed-up (at 5, a
    # fresh clone's suite: a 1.35 s gap, 21 % of the periods late, and the truth at 2.89 m/s after the jump)
    speedup = 3
    offset = PositionOffset(north_m=20.0)
    with start("ardupilot", speedup, instance=6, observer=True) as sitl, Relay(sitl.connect, offset) as relay:
        obs = Observer(sitl.observer_url)
        try:
            truth = TruthLog(obs, "ardupilot")
            # --max-late 1: the relay's thread shares this test process with the observer's and the truth's, and
            # on a busy machine forwards the stream in bursts (a CI run: 23 % of the periods late, each burst's
            # older setpoints replaced); --max-slow 1: beside two busy loops apf-gcs's answers slipped too (exit
            # 14). This test is of the jump, not of the schedule
            flight = gcs("--connect", relay.connect, *sitl.failsafe_flags, "--mission",
                         str(MISSION_DIR / "circle.yaml"), "--speedup", str(speedup), "--max-speed", str(MAX_SPEED),
                         "--duration", "50", "--max-late", "1", "--max-slow", "1", log_dir=tmp_path)
            csv = tmp_path / "circle.csv"
            truth.record(lambda: (csv.exists() and csv.read_text().count("\n") > 600) or flight.poll() is not None,
                         240)
            offset.on = True  # 30 s into the mission: on the circle at 0.7 m/s
            truth.record(lambda: flight.poll() is not None, 240)
            rc, summary, err = finish(flight, timeout_s=30)
        finally:
            obs.close()
    assert offset.altered > 100 and offset.first_ms is not None
    brake = truth.between(offset.first_ms, offset.first_ms + 2000.0)  # the brake's 2 s (vehicle)
    moved = np.hypot(brake[:, 1] - brake[0, 1], brake[:, 2] - brake[0, 2]).max()
    after = truth.between(offset.first_ms, offset.first_ms + 10000.0)  # the brake, and 8 s flown on after it
    fastest_after, fastest = after[:, 3].max(), truth.between(0, math.inf)[:, 3].max()
    print(f"the jump: moved {moved:.2f} m in the brake, fastest {fastest_after:.2f} m/s in the 10 s from it and "
          f"{fastest:.2f} m/s in the flight; exit {rc}; {summary.get('estimate')}; {summary.get('limits')}; "
          f"schedule {summary.get('schedule')}")
    assert moved <= 1.0 and fastest_after <= MAX_SPEED
    # the whole flight within the limit plus attitude output's overshoot, as the stall's test allows: on a busy
    # machine the relay forwards in bursts and ArduCopter's attitude loop swung at full tilt to 1.77 m/s once,
    # commanded 0.2-0.7 m/s (a fly-away is 12 m/s)
    assert fastest <= MAX_SPEED + 0.5, fastest
    assert rc == 0 and summary["end_reason"] == "mission complete", err
    assert summary["flight_stats"]["estimate_jumps"] == 1
    assert summary["estimate"]["frame_offset_enu_m"] == pytest.approx([0.0, 20.0, 0.0], abs=0.3)
    assert summary["rms_error_m"] < 0.5  # it tracked on, in its re-referenced frame
