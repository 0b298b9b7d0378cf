"""The simulator's onboard autopilot (pure) and the vehicle state machine
(pure, no sockets): wind rejection, signs, modes."""

import math

import numpy as np
import pytest

from apf_gcs.core.models import onboard as autopilot
from apf_sim.vehicle import Landed, Mode, Result, Vehicle


def ready_vehicle() -> Vehicle:
    """A vehicle past its boot, pre-arm and EKF start-up (those are tested in test_sim_autopilots)."""
    v = Vehicle()
    for name in ("SIM_BOOT_S", "SIM_PREARM_S", "SIM_EKF_S"):
        v.params[name].value = 0.0
    v.step()
    return v


def airborne(wind_m_s: float = 0.0, direction_deg: float = 0.0) -> Vehicle:
    v = ready_vehicle()
    v.params["SIM_WIND_SPD"].value = wind_m_s
    v.params["SIM_WIND_DIR"].value = direction_deg
    assert v.set_mode(Mode.GUIDED)[0] == Result.ACCEPTED
    assert v.arm(True)[0] == Result.ACCEPTED
    assert v.takeoff(1.5)[0] == Result.ACCEPTED
    for _ in range(1500):
        v.step()
    return v


def fly(v: Vehicle, seconds: float, vel=(0.0, 0.0, 0.0), yaw_rate=0.0):
    for _ in range(int(seconds / v.dt_s)):
        v.velocity_setpoint(vel, None, yaw_rate)
        v.step()


def test_velocity_commands_feed_forward_the_model_gains_and_follow_flu_signs():
    # facing north (ENU yaw pi/2), 1 m/s north is forward, 1 m/s west is left
    (roll, pitch, yaw, vert), _ = autopilot.velocity_commands((-1.0, 1.0, 0.5), 0.6, math.pi / 2, (-1.0, 1.0))
    assert pitch == pytest.approx(1 / 3.778) and roll == pytest.approx(1 / 2.885)
    assert vert == pytest.approx(0.5 / 0.885) and yaw == pytest.approx(0.6 / 1.265)


def test_a_steady_wind_is_rejected_in_hover():
    v = airborne(wind_m_s=2.0, direction_deg=45.0)  # from the north-east
    fly(v, 20.0)
    p0 = v.position_enu_m
    fly(v, 10.0)
    assert math.dist(p0, v.position_enu_m) < 0.05
    assert math.hypot(*v.velocity_enu_m_s[:2]) < 0.01


def test_the_wind_correction_survives_a_turn():
    # a body-frame integral would point the wrong way after the drone has turned
    # (the model's speeds are body-frame states, so a turn drags the wind correction round
    # with it and the slow speed poles, 1.5 and 2.2 s, lag behind: some drift while turning)
    v = airborne(wind_m_s=1.5, direction_deg=0.0)
    fly(v, 20.0)
    speeds = []
    for _ in range(40):
        fly(v, 0.25, yaw_rate=0.8)  # a full turn and a half
        speeds.append(math.hypot(*v.velocity_enu_m_s[:2]))
    assert sum(speeds) / len(speeds) < 0.6  # against a 1.5 m/s wind
    fly(v, 15.0)
    assert math.hypot(*v.velocity_enu_m_s[:2]) < 0.02
    assert math.hypot(*v.guided.integral) * autopilot.GAINS.k_int_1_s == pytest.approx(1.5, abs=0.02)  # = the wind


def test_the_integral_does_not_wind_up_against_saturation():
    g = autopilot.Gains()
    integral = autopilot.NO_INTEGRAL
    for _ in range(1000):  # 10 m/s asked for: the commands saturate, the integral must not grow
        cmd, integral = autopilot.velocity_commands((10.0, 0.0, 0.0), 0.0, 0.0, (0.0, 0.0), integral, 0.01, g)
    assert cmd[1] == 1.0 and integral == (0.0, 0.0)


def test_ground_idle_disarms_after_the_delay_and_land_disarms_after_touchdown():
    v = ready_vehicle()
    v.params["DISARM_DELAY"].value = 2.0
    v.set_mode(Mode.GUIDED)
    v.arm(True)
    for _ in range(190):
        v.step()
    assert v.armed
    for _ in range(20):
        v.step()
    assert not v.armed
    v = airborne()
    assert v.land()[0] == Result.ACCEPTED
    for _ in range(800):
        v.step()
    assert v.landed == Landed.ON_GROUND and not v.armed and v.position_enu_m[2] == 0.0


def test_arming_is_refused_where_copter_refuses_it():
    v = ready_vehicle()
    v.set_mode(Mode.LAND)
    assert v.arm(True)[0] == Result.DENIED
    v.set_mode(Mode.STABILIZE)
    assert v.takeoff(1.0)[0] == Result.FAILED  # not GUIDED (ArduCopter answers FAILED, not DENIED)
    v.set_mode(Mode.GUIDED)
    assert v.takeoff(1.0)[0] == Result.FAILED  # not armed
    v.arm(True)
    assert v.takeoff(float("nan"))[0] == Result.DENIED and v.takeoff(500.0)[0] == Result.DENIED


def test_a_vehicle_flying_a_trajectory_ignores_setpoints():
    from apf_gcs.core.mission import compile_mission

    traj = compile_mission({"start_m": [0, 0, 1], "speed_m_s": 0.5, "path": [{"line": {"to_m": [5, 0]}}]})
    v = Vehicle()
    v.fly_trajectory(traj)
    for _ in range(500):
        v.velocity_setpoint((0.0, 3.0, 0.0), None, None)
        v.step()
    assert v.counters["ignored_not_guided"] == 500
    assert v.position_enu_m[0] > 1.5 and abs(v.position_enu_m[1]) < 0.1
    assert np.isfinite(v.position_enu_m).all()


def test_that_the_simulators_mode_numbers_are_pymavlinks_arducopter_modes():
    from apf_gcs.mavlink.dialect import mavutil

    assert {int(m): m.name for m in Mode} == {int(m): mavutil.mode_mapping_acm[int(m)] for m in Mode}


@pytest.mark.parametrize(("mode", "stick_pwm", "lands"), [
    (Mode.LOITER, 1000, True), (Mode.LOITER, 1500, False), (Mode.LOITER, 1580, False), (Mode.BRAKE, 1000, False)])
def test_loiter_flies_the_throttle_stick_and_brake_holds_without_one(mode, stick_pwm, lands):
    # as ArduCopter SITL: with no pilot its stick rests at 1000, and LOITER descends at PILOT_SPEED_UP to
    # the ground ("SIM Hit ground at 2.5 m/s", then disarmed); BRAKE holds, whatever the stick
    v = airborne()
    v.params["SIM_RC_THR"].value = stick_pwm
    z0 = v.position_enu_m[2]
    assert v.set_mode(mode)[0] == Result.ACCEPTED
    for _ in range(int(1.0 / v.dt_s)):  # 1 s: as fast as the AR Drone descends
        v.step()
    assert (z0 - v.position_enu_m[2] > 0.5) is lands
    for _ in range(int(20.0 / v.dt_s)):
        v.step()
    assert (v.landed == Landed.ON_GROUND and not v.armed) is lands
    if not lands:
        assert v.position_enu_m[2] == pytest.approx(z0, abs=0.1)
