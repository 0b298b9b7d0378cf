"""``apf-gcs formation`` against three bundled apf-sims, one link each, each booted under its slot with its
own home (its own local frame, as three vehicles are): the hub must put them in one frame to keep them
apart. About a mission the three step together in lockstep (flight/barrier.py), at ``--speedup max``. About a
feed, whose sender keeps the wall's clock, they pace themselves at speed-up 2: one apf-gcs process flies all
three beside three simulators, and at 5 with two busy loops on the two cores its setpoints came late (a slot
RMS of 1.9 m)."""

import csv
import json
import math
import os
import signal
import time

import pytest

from pathlib import Path

from apf_gcs.testing.formation_flights import tracking_s
from apf_gcs.testing.procs import MISSION_DIR, gcs, soundly
from apf_gcs.testing.sitl import said_slipped

pytestmark = pytest.mark.integration
MISSION = str(MISSION_DIR / "figure_eight_three.yaml")  # abreast, 2 m apart, the outer two cross at the turns
SPEEDUP = "max"  # in lockstep
FEED_SPEEDUP = "2"  # paced by the wall (at 3, a busy machine flew a slot 2 m off)


def read(path):
    return json.loads(path.read_text())


def test_three_vehicles_fly_the_figure_eight_in_their_slots_and_never_nearer_than_the_minimum(tmp_path):
    proc = gcs("formation", MISSION, "--speedup", SPEEDUP, "--duration", "45", log_dir=tmp_path)
    out, err = proc.communicate(timeout=240)
    s = json.loads(out.strip().splitlines()[-1])
    assert proc.returncode == 0 and s["exit_code"] == 0 and s["end_reason"] == "formation complete", err
    assert s["vehicles"] == 3 and [v["exit_code"] for v in s["per_vehicle"]] == [0, 0, 0], s["per_vehicle"]
    assert s["min_separation_m"] >= 1.0 and s["inside_separation_s"] == 0.0, s
    assert all(r is not None and r <= 0.4 for r in s["slot_rms_m"]), s["slot_rms_m"]
    # each sim's home is under its slot (2 m apart, north at heading east): the hub found their origins
    o = s["origins_enu_m"]
    assert [round(x[1] - o[0][1], 1) for x in o] == [0.0, 2.0, 4.0] and all(abs(x[0] - o[0][0]) < 0.01 for x in o), o
    assert s["lost"] == [] and read(tmp_path / "summary.json") == s
    for k in (1, 2, 3):
        v = read(tmp_path / f"vehicle-{k}" / "summary.json")
        assert v["end_reason"] == "formation complete" and v["final_armed"] is True, v["end_reason"]
        assert v["obstacles"]["min_clearance_m"] >= 0.0 and v["obstacles"]["inside_margin_s"] == 0.0
        assert (tmp_path / f"vehicle-{k}" / "flight.tlog").stat().st_size > 10_000


def sim_pid(log_dir):
    """The bundled apf-sim whose log is in ``log_dir`` (its signing key lies there)."""
    key = str(log_dir / "bundled-sim.key")
    for pid in os.listdir("/proc"):
        if pid.isdigit():
            try:
                cmd = open(f"/proc/{pid}/cmdline", "rb").read().split(b"\0")
            except OSError:
                continue
            if b"apf_sim" in cmd and key.encode() in cmd:
                return int(pid)
    return None


def test_a_vehicle_lost_in_flight_makes_the_others_hold_their_slots_then_end_exit_13(tmp_path):
    proc = gcs("formation", MISSION, "--speedup", SPEEDUP, "--duration", "120", "--end", "hold", log_dir=tmp_path)
    deadline = time.monotonic() + 120
    while tracking_s(tmp_path / "vehicle-1" / "figure_eight_three.csv") < 28.0:  # the target is moving
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()[1]
        time.sleep(0.1)
    pid = sim_pid(tmp_path / "vehicle-2")
    assert pid is not None
    os.kill(pid, signal.SIGKILL)  # vehicle 2 is gone
    out, err = proc.communicate(timeout=120)
    s = json.loads(out.strip().splitlines()[-1])
    assert proc.returncode == 13 and s["exit_code"] == 13, err
    assert [x["vehicle"] for x in s["lost"]] == [2], s["lost"]
    assert s["lost"][0]["why"].startswith("link lost (the bundled apf-sim exited"), s["lost"]
    assert s["end_reason"].startswith("formation broken: vehicle 2") and s["inside_separation_s"] == 0.0, s
    for k in (1, 3):  # held their slots about the stopped target, then ended with their end action (hold)
        v = read(tmp_path / f"vehicle-{k}" / "summary.json")
        assert v["exit_code"] == 13 and v["end_reason"].startswith("formation broken: vehicle 2"), v["end_reason"]
        assert v["final_armed"] is True and v["final_mode"] == "BRAKE", (v["final_mode"], v["final_armed"])
        rows = [{k: float(x) for k, x in r.items()} for r in
                csv.DictReader((tmp_path / f"vehicle-{k}" / "figure_eight_three.csv").open())]
        moving = [r["t_s"] for r in rows if r["t_s"] >= 20.0 and abs(r["target_ve_m_s"]) + abs(r["target_vn_m_s"]) > 0]
        stopped_t = moving[-1]  # the slot's last motion: the loss stopped the target
        held = [r for r in rows if r["t_s"] > stopped_t + 2.0]  # then still, the vehicle in its slot
        assert held[-1]["t_s"] - stopped_t >= 9.0, (stopped_t, held[-1]["t_s"])  # for about the 10 s hold
        assert max(r["error_m"] for r in held) < 0.3 and len({(r["target_e_m"], r["target_n_m"]) for r in held}) == 1
    assert read(tmp_path / "vehicle-2" / "summary.json")["exit_code"] == 3


def test_the_missions_obstacle_is_where_the_mission_puts_it_for_every_vehicle_and_kept_clear_in_the_world(tmp_path):
    # circle_pole_three: the middle slot drives through the pole. Each apf-sim boots at its own home (2 m apart),
    # so each vehicle's own frame has the pole elsewhere: the world frame (each CSV's position plus its
    # origin) is the judge. The one that came nearest the pole is the one whose slot runs through it (a pole
    # left where the mission's frame has it, in vehicle 2's own frame, is 2 m south of the real one)
    from apf_gcs.core.mission import load_mission
    from apf_gcs.core.obstacles import ObstacleField

    mission = MISSION_DIR / "circle_pole_three.yaml"
    proc = gcs("formation", str(mission), "--speedup", SPEEDUP, "--duration", "40", log_dir=tmp_path)
    out, err = proc.communicate(timeout=240)
    s = json.loads(out.strip().splitlines()[-1])
    assert proc.returncode == 0 and s["exit_code"] == 0, err
    assert s["min_separation_m"] >= 1.0 and s["inside_separation_s"] == 0.0, s
    world = ObstacleField(load_mission(mission).obstacles)
    nearest = []
    for k, o in enumerate(s["origins_enu_m"], start=1):
        rows = list(csv.DictReader((tmp_path / f"vehicle-{k}" / "circle_pole_three.csv").open()))
        in_world = [world.clearance_m((float(r["drone_e_m"]) + o[0], float(r["drone_n_m"]) + o[1],
                                       float(r["drone_u_m"]))) for r in rows]
        v = read(tmp_path / f"vehicle-{k}" / "summary.json")["obstacles"]
        assert min(in_world) >= 0.0 and v["inside_margin_s"] == 0.0, (k, min(in_world), v)
        nearest.append(min(in_world))
    assert nearest.index(min(nearest)) == 1 and nearest[1] < 0.7, nearest  # vehicle 2 went round the pole


def test_three_vehicles_about_a_local_positioning_feeds_target_hold_when_it_goes_silent_then_end_exit_6(tmp_path):
    # The target is a feed's (examples/lps_sender.py streams the mission's point, as a ground robot's
    # positioning would, in the world frame): the slots are about its samples, the heading frame follows
    # its measured course. The sender stops at 70 s of its clock: every vehicle holds, then ends as a
    # single flight does ("target lost", exit 6), in the air with its end action
    import subprocess
    import sys

    from apf_gcs.testing.procs import ROOT, free_udp_port

    def fly(speedup: int):
        port = free_udp_port()
        proc = gcs("formation", MISSION, "--target", f"lps:127.0.0.1:{port}", "--speedup", str(speedup), "--end",
                   "hold", "--target-lost-end", "5", log_dir=tmp_path / f"at-{speedup}")
        sender = subprocess.Popen([sys.executable, str(ROOT / "examples" / "lps_sender.py"), "--port", str(port),
                                   "--mission", MISSION, "--speedup", str(speedup), "--duration", "70"])
        try:
            out, err = proc.communicate(timeout=120 * 2 / speedup + 120)
        finally:
            sender.kill()
            sender.wait()
        return proc.returncode, json.loads(out.strip().splitlines()[-1]), err

    # (beside two busy loops and the SITL tier, the vehicles' setpoints stalled up to 0.85 s of vehicle time, and
    # a slot flew 1.06 m RMS: the schedule slipped, so it is flown again slower)
    rc, s, err = soundly(fly, int(FEED_SPEEDUP), judge=said_slipped)
    tmp_path = Path(s["log_dir"])
    assert rc == 6 and s["exit_code"] == 6 and s["end_reason"] == "target lost", (s.get("error"), err)
    assert s["schedule_slipped"] == [], s["schedule_slipped"]
    assert s["min_separation_m"] >= 1.0 and s["inside_separation_s"] == 0.0, s
    print("slot RMS per vehicle (m):", s["slot_rms_m"], s["target_stats"])
    # the heading frame on the measured course, led by its estimate's lag, its turn rate smoothed: 0.18-0.20,
    # 0.05-0.07, 0.15-0.16 m (3 runs, one with two busy loops); beside the suite's SITL tier an outer slot 0.42.
    # A slot metres off (a frame unled on the raw rate: 0.67 once) fails here; the lead itself is
    # tests/unit/test_formation.py's
    assert all(r is not None and r <= 0.5 for r in s["slot_rms_m"]), s["slot_rms_m"]
    assert s["target_stats"]["accepted"] > 500 and s["reassignments"] >= 0, s["target_stats"]
    for k in (1, 2, 3):
        v = read(tmp_path / f"vehicle-{k}" / "summary.json")
        assert v["exit_code"] == 6 and v["end_reason"] == "target lost", v["end_reason"]
        assert v["final_armed"] is True and v["final_mode"] == "BRAKE", (v["final_mode"], v["final_armed"])
        rows = list(csv.DictReader((tmp_path / f"vehicle-{k}" / "figure_eight_three.csv").open()))
        # it flew the figure eight with the target (its slot moved over 10 m), not only where it took off
        path = [(float(r["target_e_m"]), float(r["target_n_m"])) for r in rows]
        assert sum(math.dist(a, b) for a, b in zip(path[:-1], path[1:], strict=True)) > 10.0


def test_a_wall_second_stall_of_apf_gcs_over_a_formation_in_attitude_output_keeps_it_apart_and_is_said(tmp_path):
    # One apf-gcs flies all three, so a wall second off the CPU (SIGSTOP) is 2 s of every vehicle's time at
    # speed-up 2 with no setpoint. Each vehicle's last tilt lasts its GUID_TIMEOUT (0.5 s of vehicle time, as its
    # Failsafes phase set it), then apf-sim levels it; apf-gcs brakes the backlog, flies on, and ends on the
    # slipped schedule (exit 14), not as a measurement. The vehicles never close, nor speed away
    import subprocess
    import sys

    from apf_gcs.testing.procs import ROOT, free_udp_port

    port = free_udp_port()
    proc = gcs("formation", MISSION, "--target", f"lps:127.0.0.1:{port}", "--speedup", FEED_SPEEDUP,
               "--duration", "45", log_dir=tmp_path)
    sender = subprocess.Popen([sys.executable, str(ROOT / "examples" / "lps_sender.py"), "--port", str(port),
                               "--mission", MISSION, "--speedup", FEED_SPEEDUP, "--duration", "120"])
    try:
        deadline = time.monotonic() + 180
        while tracking_s(tmp_path / "vehicle-1" / "figure_eight_three.csv") < 30.0:  # the target moving, turning
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()[1]
            time.sleep(0.1)
        os.kill(proc.pid, signal.SIGSTOP)
        stopped = time.monotonic()
        while time.monotonic() - stopped < 1.0:  # (the stall itself: a wall second)
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGCONT)
        out, err = proc.communicate(timeout=240)
    finally:
        sender.kill()
        sender.wait()
    s = json.loads(out.strip().splitlines()[-1])
    assert proc.returncode == 14 and s["exit_code"] == 14 and "schedule slipped" in s["end_reason"], (s["end_reason"],
                                                                                                       err)
    assert s["min_separation_m"] >= 1.0 and s["inside_separation_s"] == 0.0, s
    for k in (1, 2, 3):
        v = read(tmp_path / f"vehicle-{k}" / "summary.json")
        assert v["schedule"]["stalls"] >= 1, (k, v["schedule"])
        rows = [{c: float(x) for c, x in r.items()} for r in
                csv.DictReader((tmp_path / f"vehicle-{k}" / "figure_eight_three.csv").open())]
        gap, at = max((b["t_s"] - a["t_s"], i) for i, (a, b) in enumerate(zip(rows[:-1], rows[1:], strict=True)))
        assert gap >= 1.5, (k, gap)  # the stall, in the vehicle's time
        moved = math.dist((rows[at]["drone_e_m"], rows[at]["drone_n_m"]),
                          (rows[at + 1]["drone_e_m"], rows[at + 1]["drone_n_m"]))
        before, after = (math.hypot(rows[i]["drone_ve_m_s"], rows[i]["drone_vn_m_s"]) for i in (at, at + 1))
        fastest = max(math.hypot(r["drone_ve_m_s"], r["drone_vn_m_s"]) for r in rows)
        print(f"vehicle {k}: a {gap:.2f} s gap, {moved:.2f} m moved over it, from {before:.2f} to {after:.2f} m/s; "
              f"fastest {fastest:.2f} m/s (limit {v['limits']['max_speed_m_s']} m/s)")
        # its last tilt held 0.5 s, then levelled: the outer slot at the turn went from 1.41 to 0.21 m/s and 0.70 m
        # over the gap. With GUID_TIMEOUT left at 3 s (--failsafe-timeout 3) it flew on at the tilt: 1.43 to
        # 1.54 m/s, 3.33 m. Then it caught up, within the speed limit
        assert after <= 0.5 * before + 0.3 and moved <= before + 0.5, (k, moved, before, after)
        assert fastest <= v["limits"]["max_speed_m_s"] + 0.25, (k, fastest, v["limits"])
