"""apf-sim behaves as the real autopilots were seen to behave (the lists in
../shared/ardupilot-sitl/README.md and ../shared/px4-sitl/README.md), over
loopback with pymavlink alone."""

import time

import pytest

from apf_gcs.testing.procs import MISSION_DIR, finish, free_udp_port, gcs, sim, sim_stats, stop
from apf_gcs.testing.simclient import mavlink, running_sim

pytestmark = pytest.mark.integration
ACCEPTED, FAILED = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_FAILED
ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
PX4_LOITER, PX4_OFFBOARD, PX4_POSCTL = 50593792, 393216, 196608


def statustext(sim, needle: str, timeout_s: float = 10.0) -> str:
    return sim.recv("STATUSTEXT", timeout_s, cond=lambda m: needle in m.text).text


def command_and_text(sim, cmd: int, *params: float) -> tuple[int, str]:
    """A command's result and the STATUSTEXT the vehicle sent with it (before or after the ACK)."""
    sim.conn.mav.command_long_send(sim.sysid, 1, cmd, 0, *params, *[0.0] * (7 - len(params)))
    result, text = None, ""
    deadline = time.monotonic() + 5
    while (result is None or not text) and time.monotonic() < deadline:
        m = sim.conn.recv_match(type=["COMMAND_ACK", "STATUSTEXT"], blocking=True, timeout=0.05)
        if m is None:
            continue
        if m.get_type() == "STATUSTEXT":
            text = m.text
        elif m.command == cmd:
            result = m.result
    return result, text


def px4_mode(sim, main: int, sub: int = 0) -> int:
    return sim.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)


def test_ardupilot_boot_reverts_a_mode_set_during_boot_to_stabilize():
    with running_sim("--speedup", "10", "--param", "SIM_BOOT_S=5", "--param", "SIM_PREARM_S=1", "--param",
                     "SIM_EKF_S=2", ready_at_once=False) as sim:
        assert sim.recv("HEARTBEAT").system_status == mavlink.MAV_STATE_BOOT
        assert sim.set_mode(4) == ACCEPTED  # ACKed during BOOT...
        assert sim.recv("HEARTBEAT", cond=lambda m: m.custom_mode == 4).system_status == mavlink.MAV_STATE_BOOT
        statustext(sim, "ArduPilot Ready")
        hb = sim.recv("HEARTBEAT", cond=lambda m: m.system_status == mavlink.MAV_STATE_STANDBY)
        assert hb.custom_mode == 0  # ...and gone at its end: STABILIZE
        sim.stop()
    assert sim.stats["mode_reverts"] == 1


def test_ardupilot_needs_a_position_estimate_before_arming_in_guided():
    with running_sim("--speedup", "10", "--param", "SIM_BOOT_S=0.5", "--param", "SIM_PREARM_S=2", "--param",
                     "SIM_EKF_S=20", ready_at_once=False) as sim:
        sim.recv("SYS_STATUS", cond=lambda m: m.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK)
        ekf = sim.recv("EKF_STATUS_REPORT")
        assert ekf.flags & mavlink.EKF_CONST_POS_MODE and not ekf.flags & mavlink.EKF_POS_HORIZ_ABS
        assert sim.set_mode(4) == ACCEPTED
        assert command_and_text(sim, ARM, 1) == (FAILED, "Arm: Need Position Estimate")
        seen = set()
        t_end = time.monotonic() + 0.5  # 5 s of sim time, before the EKF has a position
        while time.monotonic() < t_end:
            if (m := sim.conn.recv_match(blocking=True, timeout=0.05)) is not None:
                seen.add(m.get_type())
        assert "ATTITUDE" in seen and "LOCAL_POSITION_NED" not in seen
        lpn = sim.recv("LOCAL_POSITION_NED", timeout_s=10)  # the EKF has a position from 20.5 s on
        assert lpn.time_boot_ms >= 20_500
        assert sim.recv("EKF_STATUS_REPORT").flags & mavlink.EKF_POS_HORIZ_ABS
        assert sim.command(ARM, 1) == ACCEPTED


def test_ardupilot_take_off_fails_as_arducopter_does_and_an_idle_arm_times_out():
    with running_sim("--speedup", "10", "--param", "DISARM_DELAY=3") as sim:
        assert sim.command(TAKEOFF, 0, 0, 0, 0, 0, 0, 1.0) == FAILED  # STABILIZE: no user take-off
        assert sim.set_mode(4) == ACCEPTED
        assert sim.command(TAKEOFF, 0, 0, 0, 0, 0, 0, 1.0) == FAILED  # not armed
        assert sim.command(ARM, 1) == ACCEPTED
        sim.recv("HEARTBEAT", cond=lambda m: m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        # armed and idle on the ground: it disarms itself after DISARM_DELAY
        hb = sim.recv("HEARTBEAT", timeout_s=10, cond=lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        assert hb.custom_mode == 4
        sim.take_off(1.0)
        assert sim.command(TAKEOFF, 0, 0, 0, 0, 0, 0, 2.0) == FAILED  # already flying


def test_px4_identity_modes_and_offboard_rules():
    with running_sim("--speedup", "10", "--autopilot", "px4", ready_at_once=False) as sim:
        hb = sim.recv("HEARTBEAT")
        assert (hb.autopilot, hb.custom_mode) == (mavlink.MAV_AUTOPILOT_PX4, PX4_LOITER)
        assert hb.system_status == mavlink.MAV_STATE_UNINIT
        sim.recv("HEARTBEAT", cond=lambda m: m.system_status == mavlink.MAV_STATE_STANDBY)
        assert sim.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_HEARTBEAT, 1e6) == FAILED
        assert sim.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, 5e4) == ACCEPTED
        assert px4_mode(sim, 6) == ACCEPTED  # OFFBOARD with no setpoints: ACKed, no effect
        assert px4_mode(sim, 9, 9) == ACCEPTED  # a mode that does not exist: ACKed, ignored
        sim.flush()
        assert all(sim.recv("HEARTBEAT").custom_mode == PX4_LOITER for _ in range(3))
        assert sim.command(ARM, 1) == ACCEPTED  # healthy by now (4.4 s)
        assert sim.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.0) == mavlink.MAV_RESULT_UNSUPPORTED
        assert sim.command(ARM, 0) == ACCEPTED


def test_px4s_estimator_status_says_how_far_off_the_position_may_be_as_sih_does():
    # PX4 SIH: pos_horiz_accuracy 0.28-0.30 m in flight, its estimate 0.26-0.31 m RMS off its truth; apf-sim's
    # estimate is off by its own SIM_POS_NOISE on each axis, so sqrt(2) of it horizontally
    with running_sim("--speedup", "10", "--autopilot", "px4", "--param", "SIM_POS_NOISE=0.2") as sim:
        status = sim.recv("ESTIMATOR_STATUS", 10.0)
        assert status.pos_horiz_accuracy == pytest.approx(0.2 * 2 ** 0.5, rel=1e-6)
        assert status.pos_vert_accuracy == pytest.approx(0.2, rel=1e-6)
    with running_sim("--speedup", "10", "--autopilot", "px4") as sim:
        assert sim.recv("ESTIMATOR_STATUS", 10.0).pos_horiz_accuracy == 0.0  # no noise, no error


def stream(sim, vn, ve, vd, seconds_sim, speedup=10):
    """Setpoints for ``seconds_sim`` of the simulator's own clock (its LOCAL_POSITION_NED time), so
    that a loaded machine changes the wall time it takes, not what the vehicle does in it."""
    newest_ms = sim.position().time_boot_ms
    t_end_ms = newest_ms + seconds_sim * 1000.0
    give_up = time.monotonic() + 20 * seconds_sim / speedup + 10.0
    while newest_ms < t_end_ms:
        assert time.monotonic() < give_up, "the simulator's clock stopped"
        sim.conn.mav.set_position_target_local_ned_send(0, sim.sysid, 1, mavlink.MAV_FRAME_LOCAL_NED, 0x0DC7, 0, 0, 0,
                                                        vn, ve, vd, 0, 0, 0, 0, 0)
        sim.pump(0.05 / speedup)
        if (m := sim.last.get("LOCAL_POSITION_NED")) is not None:
            newest_ms = max(newest_ms, m.time_boot_ms)


def offboard_and_arm(sim) -> None:
    """PX4's way in: stream, ask for OFFBOARD, see it, arm, all while streaming."""
    stream(sim, 0, 0, 0, 1.0)
    assert px4_mode(sim, 6) == ACCEPTED
    stream(sim, 0, 0, 0, 1.5)  # a heartbeat or more, still streaming
    assert sim.last["HEARTBEAT"].custom_mode == PX4_OFFBOARD
    assert sim.command(ARM, 1) == ACCEPTED


def test_px4_takes_off_on_offboard_setpoints_and_fails_safe_when_they_stop():
    with running_sim("--speedup", "10", "--autopilot", "px4") as sim:
        offboard_and_arm(sim)
        stream(sim, 0, 0, -1.0, 3.0)  # a 3 s climb demand: spool-up and ramp leave it low
        low = -sim.position().z
        stream(sim, 0, 0, -1.0, 5.0)
        high = -sim.position().z
        assert 0.0 < low < 2.0 and high > low + 2.0, (low, high)  # without spool-up and ramp: 3 m at 3 s
        # the stream stops: COM_OF_LOSS_T (1 s) later, the failsafe takes it to POSCTL
        statustext(sim, "Failsafe activated")
        hb = sim.recv("HEARTBEAT", cond=lambda m: m.custom_mode == PX4_POSCTL)
        assert hb.system_status == mavlink.MAV_STATE_CRITICAL


@pytest.mark.parametrize(("autopilot", "thrust", "climbs"), [("ardupilot", 0.5, False), ("px4", 0.5, False),
                                                             ("px4", 0.7, True)])
def test_attitude_thrust_means_what_each_autopilot_means_by_it(autopilot, thrust, climbs):
    with running_sim("--speedup", "10", "--autopilot", autopilot) as sim:
        if autopilot == "px4":
            offboard_and_arm(sim)
            stream(sim, 0, 0, -1.0, 8.0)
        else:
            sim.take_off(2.0)
        z0 = -sim.position().z
        t_end = time.monotonic() + 0.3
        while time.monotonic() < t_end:  # 3 s level, at this thrust
            sim.conn.mav.set_attitude_target_send(0, sim.sysid, 1, 0, [1, 0, 0, 0], 0, 0, 0, thrust)
            sim.pump(0.005)
        dz = -sim.position().z - z0
        assert (dz > 1.0) if climbs else (abs(dz) < 0.3), dz


def test_apf_gcs_flies_the_px4_emulation_end_to_end(tmp_path):
    # speed-up 5, paced by the wall over a real link: at 10, beside the suite's SITL tier, the emulation's offboard
    # timeout (--set-failsafe-params: half a wall second) once took the vehicle before the mission's end
    port = free_udp_port()
    vehicle = sim("--autopilot", "px4", "--mavlink", f"udpout:127.0.0.1:{port}", "--speedup", "5")
    try:
        rc, summary, err = finish(gcs("--connect", f"udpin:127.0.0.1:{port}", "--set-failsafe-params", "--mission",
                                      str(MISSION_DIR / "circle.yaml"), "--speedup", "5", "--alt-offset", "2.5",
                                      "--duration", "40", "--end", "land", log_dir=tmp_path))
    finally:
        stats = sim_stats(stop(vehicle))
    assert rc == 0, err
    assert summary["autopilot"] == "PX4" and summary["end_reason"] == "mission complete"
    assert summary["final_armed"] is False
    # landed and auto-disarmed, PX4 reads OFFBOARD again (its README): apf-gcs was done by then
    assert stats["mode"] == "GUIDED"
    assert summary["rms_error_m"] < 0.5 and summary["flight_stats"]["climb_setpoints"] > 20
    assert (stats["armed"], stats["landed"], stats["offboard_failsafes"]) == (False, "ON_GROUND", 0)
