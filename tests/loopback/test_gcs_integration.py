"""apf-gcs and apf-sim as separate processes on 127.0.0.1, at --speedup >= 10."""

import json
import signal
import socket
import subprocess
import sys
import time

import pytest

from apf_gcs.testing.procs import (LONG, MISSION_DIR, ROOT, TRACK_S, fault_proxy, finish, free_udp_port, gcs,
                                   offline_metrics, proxy_stats, sim, sim_stats, soundly, stop, tlog_messages,
                                   wait_for_rows)

pytestmark = pytest.mark.integration
SPEEDUP = "20"


# each output on a mission with corners and one without: velocity output (the default) on the rectangle,
# attitude output, which flies at speed-up 10 and so takes twice as long, on the figure eight; APF_LONG=1
# every mission in velocity output and both in attitude output (all eight: benchmarks/live_vs_offline.py)
FLOWN = ([(m, "velocity") for m in ("rectangle", "triangle", "circle", "figure_eight")]
         + [("rectangle", "attitude"), ("figure_eight", "attitude")]) if LONG else [("rectangle", "velocity"),
                                                                                   ("figure_eight", "attitude")]


@pytest.mark.parametrize(("mission", "output"), FLOWN)
def test_flight_tracks_like_the_offline_simulation(tmp_path, mission, output):
    path = MISSION_DIR / f"{mission}.yaml"
    # in lockstep with the bundled apf-sim, as fast as the cores allow: the vehicle waits for each setpoint, so
    # neither output's result depends on the machine's load (open loop on the tilt, attitude output would)
    rc, summary, err = finish(gcs("--mission", str(path), "--speedup", "max", "--output", output,
                                  "--duration", f"{TRACK_S:g}", log_dir=tmp_path))
    assert rc == 0, err
    assert summary["end_reason"] == "mission complete"
    offline = offline_metrics(path, TRACK_S, output=output).rms_error_m
    # On an idle machine live/offline is 1.01-1.10 (benchmarks/live_vs_offline.py, in the README);
    # with both cores loaded it reached 1.30, since every ms of wall latency is speed-up times as much
    # vehicle time. That figure is the benchmark's; this test catches a broken live path (a sign or
    # frame slip flies several times worse, or away), and holds on a busy machine.
    assert summary["rms_error_m"] == pytest.approx(offline, rel=0.5), (summary["rms_error_m"], offline)
    assert summary["window_to_s"] >= TRACK_S - 0.1  # all of it, on the vehicle's clock (counts are benchmark figures)
    # complete logs: the CSV, the figure, a .tlog that pymavlink's log reader reads in both directions
    assert (tmp_path / f"{mission}.png").stat().st_size > 10_000
    kinds = {m.get_type() for m in tlog_messages(tmp_path / "flight.tlog")}
    sent = "SET_POSITION_TARGET_LOCAL_NED" if output == "velocity" else "SET_ATTITUDE_TARGET"
    assert {sent, "LOCAL_POSITION_NED", "ATTITUDE", "HEARTBEAT", "COMMAND_LONG", "COMMAND_ACK"} <= kinds
    assert sim_stats((tmp_path / "apf-sim.log").read_text())["mode"] == "BRAKE"  # holding at the end
    assert_the_csv_shows_the_setpoints_sent(tmp_path, mission, output)


def assert_the_csv_shows_the_setpoints_sent(tmp_path, mission, output):
    """Each CSV row marked sent is the setpoint of the same vehicle time in the .tlog, field for field."""
    import csv
    import math

    from apf_gcs.core.frames import euler_to_quaternion

    with (tmp_path / f"{mission}.csv").open() as f:
        rows = [r for r in csv.DictReader(f) if r["sp_sent"] == "1.0"]
    kind = "SET_POSITION_TARGET_LOCAL_NED" if output == "velocity" else "SET_ATTITUDE_TARGET"
    by_time = {m.time_boot_ms: m for m in tlog_messages(tmp_path / "flight.tlog") if m.get_type() == kind}
    assert len(rows) > 1000
    for r in rows:
        m = by_time[int(float(r["vehicle_time_ms"]))]
        if output == "velocity":
            want = (m.vx, m.vy, m.vz, m.yaw_rate)
            got = tuple(float(r[c]) for c in ("sp_vn_m_s", "sp_ve_m_s", "sp_vd_m_s", "sp_yaw_rate_frd_rad_s"))
            assert math.isnan(float(r["sp_thrust"]))
        else:
            want = (*m.q, m.body_yaw_rate, m.thrust)
            q = euler_to_quaternion(*(float(r[c]) for c in ("sp_roll_frd_rad", "sp_pitch_frd_rad", "sp_yaw_ned_rad")))
            got = (*q, float(r["sp_yaw_rate_frd_rad_s"]), float(r["sp_thrust"]))
        assert got == pytest.approx(want, abs=1e-5), (r["vehicle_time_ms"], got, want)


def test_mavlogdump_reads_the_tlog(tmp_path):
    rc, _, err = finish(gcs("--mission", str(MISSION_DIR / "circle.yaml"), "--speedup", SPEEDUP, "--duration", "5",
                            log_dir=tmp_path))
    assert rc == 0, err
    dump = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types",
                           "SET_POSITION_TARGET_LOCAL_NED", str(tmp_path / "flight.tlog")],
                          capture_output=True, text=True, timeout=60)
    if dump.returncode != 0:  # older pymavlink: the script is installed but not importable as a module
        dump = subprocess.run(["mavlogdump.py", "--types", "SET_POSITION_TARGET_LOCAL_NED",
                               str(tmp_path / "flight.tlog")], capture_output=True, text=True, timeout=60)
    assert dump.returncode == 0, dump.stderr
    lines = [ln for ln in dump.stdout.splitlines() if "SET_POSITION_TARGET_LOCAL_NED" in ln]
    # MAVProxy's reader sees every setpoint the log holds (how many were sent is a benchmark figure)
    written = [m for m in tlog_messages(tmp_path / "flight.tlog") if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    assert len(lines) == len(written) > 10 and "type_mask : 1479" in lines[-1]


def test_lps_feed_is_tracked(tmp_path):
    import socket

    def fly(speedup: int):
        port, log_dir = free_udp_port(), tmp_path / f"speedup-{speedup}"
        flight = gcs("--target", f"lps:127.0.0.1:{port}", "--speedup", str(speedup), "--duration", "60",
                     "--metrics-from", "20", log_dir=log_dir)
        sender = subprocess.Popen([sys.executable, str(ROOT / "examples" / "lps_sender.py"), "--port", str(port),
                                   "--speedup", str(speedup), "--start-delay", "20", "--duration", "200"])
        try:
            # garbage on the same port is rejected and counted, never fatal; sent once tracking
            # has begun (the CSV has rows), so the feed's socket is surely bound
            wait_for_rows(log_dir / "lps.csv", 5, flight)
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            for junk in (b"\xff\xfe", b"{not json", b'{"t": 1, "x": "nan"}', b"1,2,3",
                         b'{"t": NaN, "x": 1, "y": 2, "z": 3}', b"5,1e999,0,0", b"[1,2,3,4]"):
                s.sendto(junk, ("127.0.0.1", port))
            return finish(flight)
        finally:
            sender.kill()
            sender.wait()

    rc, summary, err = soundly(fly, 10)  # flown again at half the speed-up if its schedule slipped
    assert rc == 0, err
    assert summary["rms_error_m"] < 0.5
    rejected = sum(v for k, v in summary["target_stats"].items() if k.startswith("rejected"))
    assert rejected >= 6 and summary["target_stats"]["accepted"] > 300


def test_a_second_vehicle_is_tracked_over_mavlink(tmp_path):
    vstats: dict = {}

    def fly(speedup: int):
        port = free_udp_port()
        target = sim("--sysid", "2", "--mission", str(MISSION_DIR / "circle_target.yaml"), "--mavlink",
                     f"udpout:127.0.0.1:{port}", "--speedup", str(speedup))
        vehicle = sim("--sysid", "1", "--mavlink", f"udpout:127.0.0.1:{port}", "--speedup", str(speedup))
        try:
            return finish(gcs("--connect", f"udpin:127.0.0.1:{port}", "--set-failsafe-params", "--target",
                              "mavlink:2", "--speedup", str(speedup), "--duration", "60", "--metrics-from", "15",
                              log_dir=tmp_path))
        finally:
            stop(target)
            vstats.update(sim_stats(stop(vehicle)))

    rc, summary, err = soundly(fly, 10)
    assert rc == 0, err
    # the target's velocity is a finite difference of its positions, as they arrive: the error grows
    # with the machine's load (0.56 m with a soak running beside); a frame or sign slip flies metres off
    assert summary["rms_error_m"] < 1.0
    assert summary["target_stats"]["accepted"] > 400
    assert vstats["mode"] == "BRAKE"


@pytest.mark.parametrize("end", ["hold", "land"])
def test_sigint_mid_flight_leaves_it_holding_or_landed_with_complete_logs(tmp_path, end):
    flight = gcs("--mission", str(MISSION_DIR / "rectangle.yaml"), "--speedup", "10", "--end", end, log_dir=tmp_path)
    deadline = time.monotonic() + 30
    while not (tmp_path / "flight.tlog").exists() or (tmp_path / "flight.tlog").stat().st_size < 200_000:
        assert time.monotonic() < deadline and flight.poll() is None
        time.sleep(0.2)
    flight.send_signal(signal.SIGINT)
    rc, summary, err = finish(flight, timeout_s=60)
    assert rc == 130, err
    assert summary["end_reason"] == "interrupted" and summary["steps"] > 10
    stats = sim_stats((tmp_path / "apf-sim.log").read_text())
    if end == "land":
        assert (stats["landed"], stats["armed"]) == ("ON_GROUND", False)
    else:
        assert (stats["mode"], stats["landed"]) == ("BRAKE", "IN_AIR")
    msgs = tlog_messages(tmp_path / "flight.tlog")
    # the stream stopped with a stop setpoint: zero velocity, then the end action's mode change
    stops = [m for m in msgs if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"][-3:]
    assert all((m.vx, m.vy, m.vz, m.yaw_rate) == (0, 0, 0, 0) for m in stops)
    assert json.loads((tmp_path / "summary.json").read_text())["exit_code"] == 130
    assert (tmp_path / "rectangle.csv").read_text().count("\n") == summary["steps"] + 1


@pytest.mark.parametrize("takeover", ["mode", "disarm"])
def test_a_pilot_taking_over_stops_apf_gcs_commanding(tmp_path, takeover):

    from apf_gcs.mavlink.dialect import connect

    port = free_udp_port()
    # the pilot's throttle stick centred, as a pilot taking over in LOITER holds it (it flies the stick)
    vehicle = sim("--mavlink", f"udpin:127.0.0.1:{port}", "--speedup", "10", "--param", "SIM_RC_THR=1500")
    pilot = connect(f"udpout:127.0.0.1:{port}", source_system=254)
    try:
        flight = gcs("--connect", f"udpout:127.0.0.1:{port}", "--set-failsafe-params",
                     "--mission", str(MISSION_DIR / "circle.yaml"),
                     "--speedup", "10", log_dir=tmp_path)
        pilot.mav.heartbeat_send(6, 8, 0, 0, 0)
        wait_for_rows(tmp_path / "circle.csv", 20, flight)  # tracking is under way
        if takeover == "mode":
            pilot.mav.command_long_send(1, 1, 176, 0, 1, 5, 0, 0, 0, 0, 0)  # DO_SET_MODE LOITER
        else:
            pilot.mav.command_long_send(1, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0)  # forced disarm
        rc, summary, err = finish(flight, timeout_s=30)
    finally:
        vstats = sim_stats(stop(vehicle))
        pilot.close()
    assert rc == 5, err
    msgs = tlog_messages(tmp_path / "flight.tlog")

    def first_heartbeat(cond, start=0):
        return next(i for i, m in enumerate(msgs) if i >= start and m.get_type() == "HEARTBEAT"
                    and m.get_srcSystem() == 1 and cond(m))

    if takeover == "mode":
        assert "the vehicle left GUIDED for LOITER: apf-gcs stopped commanding" in err
        assert vstats["mode"] == "LOITER" and vstats["armed"]  # the pilot's mode stands
        i = first_heartbeat(lambda m: m.custom_mode == 5)
    else:
        assert "the vehicle was disarmed: apf-gcs stopped commanding" in err
        assert not vstats["armed"]
        armed = first_heartbeat(lambda m: m.base_mode & 128)
        i = first_heartbeat(lambda m: not m.base_mode & 128, start=armed)
    after = [m for m in msgs[i:] if m.get_type() in ("SET_POSITION_TARGET_LOCAL_NED", "COMMAND_LONG")]
    assert after == []  # nothing sent once the pilot had the vehicle


def test_link_loss_ends_the_flight_with_exit_3_and_logs(tmp_path):
    port = free_udp_port()
    vehicle = sim("--mavlink", f"udpout:127.0.0.1:{port}", "--speedup", "10")
    flight = gcs("--connect", f"udpin:127.0.0.1:{port}", "--set-failsafe-params",
                 "--mission", str(MISSION_DIR / "circle.yaml"),
                 "--speedup", "10", log_dir=tmp_path)
    wait_for_rows(tmp_path / "circle.csv", 20, flight)  # tracking, in the air
    vehicle.kill()
    vehicle.wait()
    rc, summary, err = finish(flight, timeout_s=60)  # how fast: benchmarks/perf/reaction.py
    assert rc == 3, err
    assert "link lost" in summary["end_reason"] and "LOCAL_POSITION_NED" in err
    assert (tmp_path / "circle.csv").exists() and tlog_messages(tmp_path / "flight.tlog")


def test_a_lost_target_makes_it_hold_then_end(tmp_path):
    port = free_udp_port()
    flight = gcs("--target", f"lps:127.0.0.1:{port}", "--speedup", "10", "--duration", "120",
                 "--target-lost-end", "10", "--end", "hold", log_dir=tmp_path)
    sender = subprocess.Popen([sys.executable, str(ROOT / "examples" / "lps_sender.py"), "--port", str(port),
                               "--speedup", "10", "--start-delay", "5", "--duration", "25"])
    try:
        rc, summary, err = finish(flight, timeout_s=60)
    finally:
        sender.kill()
        sender.wait()
    assert rc == 6, err
    assert summary["end_reason"] == "target lost" and summary["hold_setpoints"] > 150
    stats = sim_stats((tmp_path / "apf-sim.log").read_text())
    assert (stats["mode"], stats["landed"]) == ("BRAKE", "IN_AIR")


def test_no_vehicle_is_a_clear_error_and_exit_3(tmp_path):
    port = free_udp_port()
    r = subprocess.run([sys.executable, "-m", "apf_gcs", "--connect", f"udpin:127.0.0.1:{port}", "--mission",
                        str(MISSION_DIR / "circle.yaml"), "--heartbeat-timeout", "1", "--log-dir", str(tmp_path),
                        "--quiet"], capture_output=True, text=True, timeout=30)
    assert r.returncode == 3
    assert r.stderr.strip() == "apf-gcs: error: timed out after 1 s waiting for a heartbeat from system 1"


def test_a_refused_connection_is_exit_3_with_a_summary(tmp_path):
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    r = subprocess.run([sys.executable, "-m", "apf_gcs", "--connect", f"tcp://127.0.0.1:{port}", "--mission",
                        str(MISSION_DIR / "circle.yaml"), "--log-dir", str(tmp_path), "--quiet"],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 3
    assert r.stderr.strip() == f"apf-gcs: error: cannot reach the vehicle at tcp:127.0.0.1:{port}: Connection refused"
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert (summary["exit_code"], summary["end_reason"]) == (3, "no vehicle")


@pytest.mark.parametrize(("args", "message"), [
    (["--rate", "5"], "must be in 10..100 Hz"),
    (["--rate", "nan"], "must be finite"),
    (["--speedup", "0"], "must be in 0.01..1000"),
    (["--target", "lps:nowhere"], "expected lps:HOST:PORT"),
    (["--sysid", "300"], "must be in 1..255"),
    (["--output", "thrust"], "invalid choice"),
    (["--v-max", "inf"], "must be finite"),
    ([], "--mission FILE is needed"),
    (["--mission", "missing.yaml"], "missing.yaml: no such file"),
    (["--connect", "bogus:x", "--mission", "missions/circle.yaml"], "'bogus:x': unknown form (accepted: "),
    (["--connect", "udpin:127.0.0.1:99999", "--mission", "missions/circle.yaml"], "the port '99999' is not in"),
    (["--lockstep", "--target", "lps:127.0.0.1:9"], "--lockstep is for a flight about a mission's target"),
])
def test_bad_flags_are_one_line_errors(tmp_path, args, message):
    r = subprocess.run([sys.executable, "-m", "apf_gcs", *args, "--log-dir", str(tmp_path), "--quiet"],
                       capture_output=True, text=True, timeout=30, cwd=ROOT)
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().count("\n") == 0 and message in r.stderr and "Traceback" not in r.stderr


def test_an_lps_port_in_use_is_a_one_line_error_with_logs(tmp_path):
    import socket

    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", 0))
    port = busy.getsockname()[1]
    try:
        r = subprocess.run([sys.executable, "-m", "apf_gcs", "--target", f"lps:127.0.0.1:{port}", "--speedup", "10",
                            "--log-dir", str(tmp_path), "--quiet"], capture_output=True, text=True, timeout=60)
    finally:
        busy.close()
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and f"cannot listen for the LPS feed on 127.0.0.1:{port}" in r.stderr
    assert json.loads((tmp_path / "summary.json").read_text())["exit_code"] == 2


def test_a_killed_controller_leaves_readable_logs(tmp_path):
    flight = gcs("--mission", str(MISSION_DIR / "circle.yaml"), "--speedup", "20", log_dir=tmp_path)
    csv_path = tmp_path / "circle.csv"
    wait_for_rows(csv_path, 100, flight)
    time.sleep(0.3)  # not a readiness wait: the kill lands at some moment past a flush
    flight.kill()  # SIGKILL: no cleanup at all
    flight.communicate(timeout=10)
    lines = csv_path.read_text().splitlines()
    assert len(lines) > 100 and all(len(ln.split(",")) == len(lines[0].split(",")) for ln in lines[:-1])
    # the CSV is flushed every vehicle second: at speed-up 20, the .tlog's newest position (flushed
    # on wall time and by its own buffer) is at most about a second of vehicle time past it
    header = lines[0].split(",")
    last_row_ms = float(lines[-2 if len(lines[-1].split(",")) != len(header) else -1].split(",")[
        header.index("vehicle_time_ms")])
    newest_ms = max(m.time_boot_ms for m in tlog_messages(tmp_path / "flight.tlog")
                    if m.get_type() == "LOCAL_POSITION_NED")
    assert newest_ms - last_row_ms <= 1000 + 100, (newest_ms, last_row_ms)
    # and the summary so far is there, valid JSON, saying the flight did not end
    progress = json.loads((tmp_path / "summary.json").read_text())
    assert progress["exit_code"] is None and progress["end_reason"] == "in flight"
    kinds = {m.get_type() for m in tlog_messages(tmp_path / "flight.tlog")}
    assert {"SET_POSITION_TARGET_LOCAL_NED", "LOCAL_POSITION_NED"} <= kinds
    # the bundled simulator (in a session of its own) notices it was orphaned and stops
    log = tmp_path / "apf-sim.log"
    deadline = time.monotonic() + 10
    while "apf-sim: stats" not in log.read_text():
        assert time.monotonic() < deadline, "the orphaned apf-sim kept running"
        time.sleep(0.2)
    assert sim_stats(log.read_text())["watchdog_stop"] == 1


def test_a_refused_command_is_exit_4_and_leaves_the_vehicle_disarmed(tmp_path):
    rc, summary, err = finish(gcs("--mission", str(MISSION_DIR / "circle.yaml"), "--speedup", "10",
                                  "--takeoff-alt", "150", log_dir=tmp_path), timeout_s=60)
    assert rc == 4
    # the vehicle's own STATUSTEXT says why
    assert err.strip() == ("apf-gcs: error: vehicle refused NAV_TAKEOFF: MAV_RESULT_DENIED "
                           "(Takeoff: altitude 150.0 out of range 0.1..100 m)")
    assert summary["end_reason"] == "refused: NAV_TAKEOFF MAV_RESULT_DENIED"
    stats = sim_stats((tmp_path / "apf-sim.log").read_text())
    assert (stats["armed"], stats["landed"]) == (False, "ON_GROUND")


# CI: 300 s of vehicle time at speed-up 30; APF_LONG=1: the 30-minute soak, 36,000 s at speed-up 20
SOAK_S, SOAK_SPEEDUP = (36000, 20) if LONG else (300, 30)


def rss_mb(pid: int) -> float | None:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


@pytest.mark.slow
def test_soak_a_long_flight_keeps_its_schedule_and_its_memory(tmp_path):
    import csv

    mission = tmp_path / "soak.yaml"
    mission.write_text(f"start_m: [0.5, 0.5, 1.0]\nstart_delay_s: 5\nduration_s: {SOAK_S}\nrepeat: {SOAK_S // 300}\n"
                       "path:\n  - figure_eight: {center_m: [0.5, 0.5], radius_m: 2.0, turns: 10}\n")
    # (gcs() flies it --no-record: the control loop's own memory. Rerun's recording, imported, adds about 80 MB and
    # grows by a few MB a wall minute, slowing: docs/viewing.md)
    flight = gcs("--mission", str(mission), "--speedup", str(SOAK_SPEEDUP), log_dir=tmp_path / "logs")
    rss = []
    while flight.poll() is None:
        if (r := rss_mb(flight.pid)) is not None:
            rss.append(r)
        time.sleep(0.5)
    rc, summary, err = finish(flight, timeout_s=SOAK_S / SOAK_SPEEDUP * 3 + 60)
    assert rc == 0, err
    assert summary["steps"] == pytest.approx(SOAK_S * 20, rel=0.005)  # 20 Hz of vehicle time, no drift
    assert summary["hold_setpoints"] == 3  # only the three stop setpoints at the end
    with open(tmp_path / "logs" / "soak.csv", newline="") as f:
        t_ms = [float(r["vehicle_time_ms"]) for r in csv.DictReader(f)]
    gaps = [b - a for a, b in zip(t_ms, t_ms[1:], strict=False)]
    assert sum(gaps) / len(gaps) == pytest.approx(50, rel=0.005)  # no drift (the periods' spread is a timing
    # figure of this shared machine: benchmarks/perf/bench_gcs.py measures the loop's jitter)
    # while tracking (leaving out the start, and the end, when the log is read back for the metrics
    # and the figure) memory is flat: the rows stream to the CSV and leave memory every vehicle second
    tracking = rss[len(rss) // 5: len(rss) * 9 // 10]
    print(f"soak: RSS {min(tracking):.1f}..{max(tracking):.1f} MB over {len(tracking) / 2:.0f} s of tracking; "
          f"RMS {summary['rms_error_m']:.3f} m")
    assert max(tracking) - min(tracking) < 8.0
    assert summary["rms_error_m"] < 0.3


def test_the_bundled_simulator_dying_ends_the_flight_at_once(tmp_path):
    flight = gcs("--mission", str(MISSION_DIR / "circle.yaml"), "--speedup", "10", log_dir=tmp_path)
    wait_for_rows(tmp_path / "circle.csv", 50, flight)
    with open(f"/proc/{flight.pid}/task/{flight.pid}/children") as f:
        (child,) = [int(p) for p in f.read().split()]
    __import__("os").kill(child, signal.SIGKILL)
    rc, summary, err = finish(flight, timeout_s=30)  # how fast: benchmarks/perf/reaction.py
    assert rc == 3
    assert "the bundled apf-sim exited with code -9" in err and summary["end_reason"] == "link lost"


def test_a_flight_starts_and_finishes_through_a_lossy_delayed_link(tmp_path):
    """20 % loss each way, 100 +- 50 ms of delay (so reordered), through apf_sim.faultproxy.
    Ten such flights are benchmarks/lossy_link.py's; this is one."""
    sim_port, proxy_port = free_udp_port(), free_udp_port()
    vehicle = sim("--mavlink", f"udpin:127.0.0.1:{sim_port}", "--speedup", "3")
    proxy = fault_proxy(proxy_port, sim_port, "--loss", "0.2", "--delay-ms", "100", "--jitter-ms", "50",
                        "--seed", "1")
    try:
        rc, summary, err = finish(gcs("--connect", f"udpout:127.0.0.1:{proxy_port}", "--set-failsafe-params",
                                      "--mission",
                                      str(MISSION_DIR / "circle.yaml"), "--speedup", "3", "--duration", "20",
                                      log_dir=tmp_path), timeout_s=240)
    finally:
        pstats = proxy_stats(stop(proxy))
        stop(vehicle)
    assert rc == 0 and summary["end_reason"] == "mission complete", err
    assert pstats["up_lost"] > 0 and pstats["down_lost"] > 0  # the loss was real
    # how well it tracks through the delay is a figure of benchmarks/lossy_link.py, not of this test


def test_a_flight_keeps_inside_its_fence_when_the_target_leaves_it(tmp_path):
    import csv
    import math

    # the circle (radius 3 m about (0, 3)) leaves a 2 m fence about the take-off point (0, 0)
    rc, summary, err = finish(gcs("--mission", "circle", "--speedup", "max", "--duration", "80",
                                  "--fence-radius", "2", "--fence-alt-max", "1.2", log_dir=tmp_path), timeout_s=180)
    assert rc == 0, err
    assert summary["flight_stats"]["target_outside_fence"] > 100
    with open(tmp_path / "circle.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    r = [math.hypot(float(x["drone_e_m"]), float(x["drone_n_m"])) for x in rows]
    assert max(r) < 2.0 + 0.3 and max(float(x["drone_u_m"]) for x in rows) < 1.2 + 0.3
    assert summary["config"]["fence_radius_m"] == 2.0


# the defaults of a real multirotor (the preview law in attitude output) and the paper's configuration;
# APF_LONG=1 also the paper's law in attitude output
@pytest.mark.parametrize(("output", "law"), [("attitude", "preview"), ("velocity", "paper")]
                         + ([("attitude", "paper")] if LONG else []))
def test_the_rigid_body_simulator_flies_like_the_offline_rigid_body(tmp_path, output, law):
    # apf-sim --model rigid-body: a held tilt accelerates it, so attitude output needs the multirotor
    # stage (the default for a vehicle apf-gcs did not start itself), and its own velocity loop is one
    # made for it. The offline loop (simulate --model rigid-body) flies the same body: a frame or
    # scaling slip between the two (thrust read as a climb rate, the tilt per command) shows here
    # (a simulator of its own, in lockstep at full speed: apf-gcs answers its steps, --lockstep)
    port = free_udp_port()
    vehicle = sim("--mavlink", f"udpin:127.0.0.1:{port}", "--speedup", "max", "--lockstep", "--model", "rigid-body")
    try:
        # 80 s: two of the rectangle's corners and the altitude step at 60 s
        rc, summary, err = finish(gcs("--connect", f"udpout:127.0.0.1:{port}", "--lockstep", "--set-failsafe-params",
                                      "--mission", str(MISSION_DIR / "rectangle.yaml"), "--output", output,
                                      "--law", law, "--duration", "80", log_dir=tmp_path), timeout_s=180)
    finally:
        stop(vehicle)
    assert rc == 0, err
    assert summary["end_reason"] == "mission complete"
    assert summary["airframe"] == ("multirotor" if output == "attitude" else None)
    offline = offline_metrics(MISSION_DIR / "rectangle.yaml", summary["window_to_s"], output=output, model="rigid-body",
                              law=law)
    # live/offline flew 1.0-1.1 here; the bound leaves room for a loaded machine's latency
    assert summary["rms_error_m"] == pytest.approx(offline.rms_error_m, rel=0.5), (summary["rms_error_m"],
                                                                                  offline.rms_error_m)
