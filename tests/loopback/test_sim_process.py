"""apf-sim as a separate process, driven over loopback with pymavlink alone."""

import hashlib
import math
import os
import signal
import socket
import subprocess
import sys
import time

import pytest

from apf_gcs.testing.simclient import mavlink, running_sim

pytestmark = pytest.mark.integration
ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
VEL_YAWRATE = 0x05C7  # 1479: velocity + yaw rate
LOCAL_NED = mavlink.MAV_FRAME_LOCAL_NED


def send_velocity(sim, vn, ve, vd, yaw_rate=0.0, mask=VEL_YAWRATE):
    sim.conn.mav.set_position_target_local_ned_send(0, sim.sysid, 1, LOCAL_NED, mask, 0, 0, 0, vn, ve, vd,
                                                    0, 0, 0, 0, yaw_rate)


def fly(sim, send, seconds_sim, speedup):
    """Stream a setpoint at 20 Hz of sim time for a while; return the last position and attitude."""
    t_end = time.monotonic() + seconds_sim / speedup
    while time.monotonic() < t_end:
        send()
        sim.pump(0.05 / speedup)
    return sim.position(), sim.attitude()


def test_heartbeat_presents_an_arducopter_quadrotor():
    with running_sim("--speedup", "5", sysid=7) as sim:
        hb = sim.recv("HEARTBEAT")
        assert hb.get_srcSystem() == 7 and hb.get_srcComponent() == 1
        assert hb.type == mavlink.MAV_TYPE_QUADROTOR and hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        assert hb.custom_mode == 0 and hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb.system_status == mavlink.MAV_STATE_STANDBY
        assert hb.get_msgbuf()[0] == 0xFD  # a MAVLink 2 frame
        for mode in (4, 5, 17, 0):
            assert sim.set_mode(mode) == ACCEPTED
            assert sim.recv("HEARTBEAT", cond=lambda m, mode=mode: m.custom_mode == mode).custom_mode == mode
        assert sim.set_mode(99) == mavlink.MAV_RESULT_DENIED
        assert sim.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
        hb = sim.recv("HEARTBEAT", cond=lambda m: m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        assert hb.system_status == mavlink.MAV_STATE_ACTIVE


def test_message_rates_follow_set_message_interval_within_ten_percent():
    with running_sim("--speedup", "10") as sim:
        for msgid, hz in ((mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50), (mavlink.MAVLINK_MSG_ID_ATTITUDE, 20),
                          (mavlink.MAVLINK_MSG_ID_VFR_HUD, 100)):
            assert sim.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msgid, 1e6 / hz) == ACCEPTED
        assert sim.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, -1) \
            == ACCEPTED
        time.sleep(0.2)
        counts = {"LOCAL_POSITION_NED": [], "ATTITUDE": [], "VFR_HUD": 0, "GLOBAL_POSITION_INT": 0, "SYS_STATUS": 0}
        t_end = time.monotonic() + 2.0  # 20 s of sim time
        while time.monotonic() < t_end:
            m = sim.conn.recv_match(blocking=True, timeout=0.05)
            if m is None:
                continue
            kind = m.get_type()
            if kind in ("LOCAL_POSITION_NED", "ATTITUDE"):
                counts[kind].append(m.time_boot_ms)
            elif kind in counts:
                counts[kind] += 1
        for kind, hz in (("LOCAL_POSITION_NED", 50), ("ATTITUDE", 20)):
            stamps = counts[kind]
            rate = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / 1000.0)
            assert rate == pytest.approx(hz, rel=0.10), kind
        assert counts["VFR_HUD"] > 20 * 100 * 0.9 * 0.8  # 100 Hz of sim time for ~20 s (wall sleep slack)
        assert counts["GLOBAL_POSITION_INT"] <= 2  # switched off
        assert counts["SYS_STATUS"] >= 15  # the 1 Hz default stays


def test_request_data_stream_sets_rates_too():
    with running_sim("--speedup", "10") as sim:
        sim.conn.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_EXTRA1, 40, 1)
        stamps = []
        t_end = time.monotonic() + 1.0
        while time.monotonic() < t_end:
            m = sim.conn.recv_match(type="ATTITUDE", blocking=True, timeout=0.05)
            if m is not None:
                stamps.append(m.time_boot_ms)
        rate = (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / 1000.0)
        assert rate == pytest.approx(40, rel=0.10)


def test_request_message_autopilot_version_timesync_and_home():
    with running_sim("--speedup", "5", "--home", "47.397742,8.545594,488") as sim:
        assert sim.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == ACCEPTED
        av = sim.recv("AUTOPILOT_VERSION")
        assert av.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        assert av.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
        assert sim.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION) == ACCEPTED
        home = sim.recv("HOME_POSITION")
        assert (home.latitude, home.longitude, home.altitude) == (473977420, 85455940, 488000)
        gp = sim.recv("GLOBAL_POSITION_INT")
        assert abs(gp.lat - 473977420) < 5 and abs(gp.lon - 85455940) < 5 and gp.relative_alt == 0
        assert sim.command(mavlink.MAV_CMD_REQUEST_MESSAGE, 99999) == mavlink.MAV_RESULT_DENIED
        assert sim.command(31999) == mavlink.MAV_RESULT_UNSUPPORTED
        sim.conn.mav.timesync_send(0, 123456789)
        ts = sim.recv("TIMESYNC", cond=lambda m: m.ts1 == 123456789)
        assert ts.tc1 > 0
        for kind in ("SYS_STATUS", "EXTENDED_SYS_STATE", "SYSTEM_TIME", "VFR_HUD"):
            sim.recv(kind, timeout_s=3)


def test_parameters_list_read_set_and_refuse_bad_values():
    with running_sim("--speedup", "5") as sim:
        sim.conn.mav.param_request_list_send(1, 1)
        names = {}
        while True:
            pv = sim.recv("PARAM_VALUE")
            names[pv.param_id] = pv.param_value
            if len(names) == pv.param_count:
                break
        assert names["GUID_TIMEOUT"] == 3.0 and "SIM_WIND_SPD" in names
        sim.conn.mav.param_set_send(1, 1, b"SIM_WIND_SPD", 2.5, mavlink.MAV_PARAM_TYPE_REAL32)
        assert sim.recv("PARAM_VALUE", cond=lambda m: m.param_id == "SIM_WIND_SPD").param_value == 2.5
        sim.conn.mav.param_set_send(1, 1, b"SIM_WIND_SPD", float("nan"), mavlink.MAV_PARAM_TYPE_REAL32)
        assert sim.recv("PARAM_VALUE", cond=lambda m: m.param_id == "SIM_WIND_SPD").param_value == 2.5
        sim.conn.mav.param_set_send(1, 1, b"GUID_TIMEOUT", 1e9, mavlink.MAV_PARAM_TYPE_REAL32)
        assert sim.recv("PARAM_VALUE", cond=lambda m: m.param_id == "GUID_TIMEOUT").param_value == 3.0
        sim.conn.mav.param_request_read_send(1, 1, b"GUID_TIMEOUT", -1)
        assert sim.recv("PARAM_VALUE", cond=lambda m: m.param_id == "GUID_TIMEOUT").param_value == 3.0
        assert sim.stop() == 0
    assert sim.stats["refused_param"] == 2


def test_velocity_setpoints_move_it_north_east_up_and_clockwise_then_it_lands_and_disarms():
    speedup = 10
    with running_sim("--speedup", str(speedup)) as sim:
        assert sim.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 2e4) \
            == ACCEPTED
        sim.take_off(1.5)
        assert sim.recv("EXTENDED_SYS_STATE", cond=lambda m: m.landed_state == mavlink.MAV_LANDED_STATE_IN_AIR)
        p0 = sim.position()
        p1, _ = fly(sim, lambda: send_velocity(sim, 0.5, 0, 0), 4, speedup)
        assert p1.x - p0.x > 1.0 and abs(p1.y - p0.y) < 0.2 and p1.vx > 0.3  # north
        p2, _ = fly(sim, lambda: send_velocity(sim, 0, 0.5, 0), 4, speedup)
        assert p2.y - p1.y > 1.0 and p2.vy > 0.3  # east
        p3, _ = fly(sim, lambda: send_velocity(sim, 0, 0, -0.5), 3, speedup)
        assert p1.z - p3.z > 1.0 and p3.vz < -0.3  # up is negative z in NED
        yaw0 = sim.attitude().yaw
        _, att = fly(sim, lambda: send_velocity(sim, 0, 0, 0, yaw_rate=0.5), 2, speedup)
        assert 0.5 < (att.yaw - yaw0) % (2 * math.pi) < 1.5 and att.yawspeed > 0.3  # clockwise
        assert sim.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == mavlink.MAV_RESULT_DENIED  # in flight
        assert sim.command(mavlink.MAV_CMD_NAV_LAND) == ACCEPTED
        sim.wait("HEARTBEAT", lambda m: m.custom_mode == 9, 5)
        sim.wait("HEARTBEAT", lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 30)
        assert sim.recv("EXTENDED_SYS_STATE", cond=lambda m: True).landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
        assert abs(sim.position().z) < 1e-6


def test_attitude_setpoints_move_it_forward_right_up_and_clockwise():
    from apf_gcs.core.frames import euler_to_quaternion

    speedup = 10
    with running_sim("--speedup", str(speedup)) as sim:
        sim.take_off(1.5)

        def send(roll, pitch, yaw_rate, thrust):
            yaw = sim.attitude().yaw
            q = euler_to_quaternion(roll, pitch, yaw)
            sim.conn.mav.set_attitude_target_send(0, 1, 1, 0, q, 0.0, 0.0, yaw_rate, thrust)

        p0 = sim.position()
        att = sim.attitude()
        assert abs(att.yaw) < 0.05  # facing north at start, as ArduCopter SITL does
        p1, a1 = fly(sim, lambda: send(0.0, -0.2, 0.0, 0.5), 3, speedup)  # nose down
        heading = a1.yaw
        fwd = (p1.x - p0.x) * math.cos(heading) + (p1.y - p0.y) * math.sin(heading)
        assert fwd > 0.8 and a1.pitch < -0.1
        p2, a2 = fly(sim, lambda: send(0.15, 0.0, 0.0, 0.5), 3, speedup)  # right side down
        right = -(p2.x - p1.x) * math.sin(heading) + (p2.y - p1.y) * math.cos(heading)
        assert right > 0.8 and a2.roll > 0.05
        p3, _ = fly(sim, lambda: send(0.0, 0.0, 0.0, 1.0), 2, speedup)
        assert p2.z - p3.z > 1.0  # thrust 1.0: climb
        yaw0 = sim.attitude().yaw
        _, a4 = fly(sim, lambda: send(0.0, 0.0, 0.6, 0.5), 2, speedup)
        assert 0.5 < (a4.yaw - yaw0) % (2 * math.pi) < 1.6  # clockwise seen from above
        sim.conn.mav.set_attitude_target_send(0, 1, 1, 3, (1, 0, 0, 0), 0, 0, 0.3, 0.5)  # partial rates
        sim.conn.mav.set_attitude_target_send(0, 1, 1, 0, (0.9, 0, 0, 0), 0, 0, 0.3, 0.5)  # not unit
        time.sleep(0.2)
        assert sim.stop() == 0
    assert sim.stats["refused_type_mask"] >= 1 and sim.stats["refused_quaternion"] >= 1


def test_the_sim_starts_facing_north():
    # ArduCopter SITL's default heading; ENU yaw pi/2. Pinned so tests above read right.
    with running_sim("--speedup", "5") as sim:
        assert abs(sim.attitude().yaw) < 0.05


def test_setpoint_timeout_stops_the_vehicle_and_it_hovers():
    speedup = 10
    with running_sim("--speedup", str(speedup), "--param", "GUID_TIMEOUT=1.5") as sim:
        sim.take_off(1.5)
        fly(sim, lambda: send_velocity(sim, 0.8, 0, 0), 3, speedup)
        t_last = sim.sim_time_s()
        moving = sim.position()
        assert moving.vx > 0.5
        # keeps the velocity until the timeout, then stops
        stopped = sim.wait("LOCAL_POSITION_NED", lambda m: m.time_boot_ms / 1000 > t_last + 5.0, 10)
        assert math.hypot(stopped.vx, stopped.vy) < 0.1 and abs(stopped.z + 1.5) < 0.1
        later = sim.wait("LOCAL_POSITION_NED", lambda m: m.time_boot_ms / 1000 > t_last + 8.0, 10)
        assert math.hypot(later.x - stopped.x, later.y - stopped.y) < 0.2
        assert sim.stop() == 0
    assert sim.stats["setpoint_timeouts"] == 1


def test_bad_setpoints_and_commands_are_refused_and_counted():
    with running_sim("--speedup", "10") as sim:
        sim.take_off(1.0)
        send_velocity(sim, float("nan"), 0, 0)
        send_velocity(sim, float("inf"), 0, 0)
        send_velocity(sim, 1e6, 0, 0)
        send_velocity(sim, 0.1, 0, 0, mask=0b110111000111 ^ 0b1000)  # velocity x only: partial group
        sim.conn.mav.set_position_target_local_ned_send(0, 1, 1, LOCAL_NED, 0b110000111111, 0, 0, 0, 0, 0, 0,
                                                        1, 1, 1, 0, 0)  # acceleration
        assert sim.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, float("nan")) != ACCEPTED
        assert sim.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, float("nan")) == mavlink.MAV_RESULT_DENIED
        assert sim.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.0) == mavlink.MAV_RESULT_FAILED
        assert sim.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196) == ACCEPTED  # forced, in flight
        sim.wait("EXTENDED_SYS_STATE", lambda m: m.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND, 20)
        assert sim.position().z == 0.0  # never below the ground
        assert sim.stop() == 0
    assert sim.stats["refused_value"] == 3 and sim.stats["refused_type_mask"] == 2


def test_setpoints_outside_guided_are_ignored():
    with running_sim("--speedup", "10") as sim:
        sim.take_off(1.0)
        assert sim.set_mode(5) == ACCEPTED  # LOITER
        p0 = sim.position()
        fly(sim, lambda: send_velocity(sim, 1.0, 0, 0), 3, 10)
        p1 = sim.position()
        assert math.hypot(p1.x - p0.x, p1.y - p0.y) < 0.1
        assert sim.stop() == 0
    assert sim.stats["ignored_not_guided"] > 10


def test_speedup_puts_sim_time_in_every_timestamp():
    # how closely sim time keeps to --speedup x the wall's is a timing figure: benchmarks/perf/bench_sim.py
    with running_sim("--speedup", "20") as sim:
        t0 = sim.sim_time_s()
        sim.wait("LOCAL_POSITION_NED", lambda m: m.time_boot_ms / 1000 > t0 + 5.0, 30)  # sim time runs on
        st = sim.recv("SYSTEM_TIME")
        assert abs(st.time_boot_ms / 1000 - sim.sim_time_s()) < 2.0  # every message on the same clock


FUZZ_N = 100_000 if os.environ.get("APF_LONG") else 10_000


def fuzz_datagrams(n: int):
    """Random bytes, truncated and corrupted real frames, unknown ids, bad CRCs, garbage values."""
    from apf_gcs.testing.fuzzing import gcs_frames, mavlink_inputs

    return mavlink_inputs(n, *gcs_frames())


@pytest.mark.slow
def test_fuzz_datagrams_never_hurt_it():
    with running_sim("--speedup", "5") as sim:
        sim.take_off(1.0)
        # find the sim's source address from a message it sent us
        sim.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
        peer = next(iter(sim.conn.clients))
        own = sim.conn.port  # the pinned peer's own socket: a stranger's datagrams never reach the parser
        sent = 0
        for dgram in fuzz_datagrams(FUZZ_N):
            own.sendto(dgram, peer)
            sent += 1
            if sent % 500 == 0:
                time.sleep(0.005)  # let the receive buffer drain
        assert sim.proc.poll() is None
        sim.flush()  # the acks of the fuzzed commands that parsed
        # each datagram is parsed alone: a truncated frame just before costs the probe nothing
        own.sendto(b"\xfd\x09", peer)
        result = sim.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, timeout_s=5)
        assert result == ACCEPTED
        sim.recv("AUTOPILOT_VERSION")
        assert sim.stop() == 0
    s = sim.stats
    assert s["bad_data"] > FUZZ_N / 10 and s["unknown_msgid"] > 0 and s["truncated_frames"] > FUZZ_N / 10
    assert "Traceback" not in sim.stderr


def send_as(sim, sysid: int, msg_of, key: bytes | None = None, sock=None) -> None:
    """A frame from system ``sysid`` (signed with ``key``), sent from our socket (or ``sock``)."""
    enc = mavlink.MAVLink(None, sysid, 190)
    if key is not None:
        enc.signing.secret_key, enc.signing.sign_outgoing, enc.signing.timestamp = key, True, 1 << 40
    peer = next(iter(sim.conn.clients))
    (sock or sim.conn.port).sendto(msg_of(enc).pack(enc), peer)


def arm_of(enc):
    return enc.command_long_encode(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)


def guided_of(enc):
    return enc.command_long_encode(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0)


def test_strangers_and_other_system_ids_are_not_obeyed():
    with running_sim("--speedup", "5", "--sysid-enforce") as sim:
        stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        send_as(sim, 255, guided_of, sock=stranger)  # another local port: the link is pinned to ours
        send_as(sim, 77, guided_of)  # our socket, but not the GCS's sysid
        # the probe that follows, from the GCS, is answered: the two before it were not obeyed
        assert sim.command(mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == ACCEPTED
        sim.pump(0.3)
        assert sim.latest("HEARTBEAT").custom_mode == 0  # still STABILIZE
        stranger.close()
        assert sim.stop() == 0
    assert sim.stats["ignored_not_gcs_sysid"] == 1 and sim.stats["commands"] == 1


def test_with_signing_only_well_signed_frames_are_obeyed():
    key = hashlib.sha256(b"apf test").digest()
    with running_sim("--speedup", "5", "--signing-key", "passphrase:apf test", signing_key=key) as sim:
        hb = sim.recv("HEARTBEAT")
        assert hb.get_msgbuf()[2] & mavlink.MAVLINK_IFLAG_SIGNED  # it signs what it sends
        send_as(sim, 255, guided_of)  # unsigned
        send_as(sim, 255, guided_of, key=hashlib.sha256(b"wrong").digest())
        sim.pump(0.3)
        assert sim.latest("HEARTBEAT").custom_mode == 0
        assert sim.set_mode(4) == ACCEPTED  # signed with the key: obeyed
        assert sim.stop() == 0
    assert sim.stats["rejected_signature"] >= 2 and "Traceback" not in sim.stderr


def test_sigint_and_sigterm_end_it_cleanly():
    for sig in (signal.SIGINT, signal.SIGTERM):
        with running_sim("--speedup", "5") as sim:
            assert sim.stop(sig) == 0
        assert sim.stats["sim_time_s"] > 0 and "Traceback" not in sim.stderr


@pytest.mark.parametrize("args", [["--speedup", "nan"], ["--speedup", "0"], ["--sysid", "0"],
                                  ["--mavlink", "udpin:0.0.0.0:14551"], ["--param", "NOPE=1"],
                                  ["--param", "GUID_TIMEOUT=-5"], ["--home", "1,2"], ["--mavlink", "bogus:thing"]])
def test_bad_flags_are_one_line_and_exit_2(args):
    r = subprocess.run([sys.executable, "-m", "apf_sim", *args, "--duration", "0.1"], capture_output=True, text=True,
                       timeout=30)
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().count("\n") == 0 and "Traceback" not in r.stderr


def test_tcp_server_connection_string_works():
    from apf_gcs.mavlink.dialect import mavutil

    port = None
    import socket as _s

    with _s.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    proc = subprocess.Popen([sys.executable, "-m", "apf_sim", "--mavlink", f"tcpin:127.0.0.1:{port}", "--speedup", "5"],
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 10
        conn = None
        while conn is None:
            try:
                conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255, retries=0)
            except OSError:
                assert time.monotonic() < deadline
                time.sleep(0.1)
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=10)
        assert hb is not None and hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        conn.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                   0, 0, 0, 0, 0, 0)
        assert conn.recv_match(type="AUTOPILOT_VERSION", blocking=True, timeout=10) is not None
        conn.close()
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(10) == 0
