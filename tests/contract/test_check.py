"""``apf-gcs --check``: the readiness verdicts in-process, fed telemetry events
(the command itself: tests/loopback/test_check_command.py)."""

from __future__ import annotations

import pytest

from apf_gcs.mavlink import telemetry as tm
from apf_gcs.flight.check import INFO, NOT_READY, OK, Readiness
from apf_gcs.mavlink.dialect import mavlink

ARDUPILOT = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
STANDBY, BOOT = mavlink.MAV_STATE_STANDBY, mavlink.MAV_STATE_BOOT
STABILIZE = 0
NOW = 100.0


GPS_NAV = {"VISO_TYPE": 0.0, "EK3_SRC1_POSXY": 3.0, "EK3_SRC1_VELXY": 3.0, "EK3_SRC1_POSZ": 1.0}  # a GPS set-up


class Pose:
    """A --vehicle-pose feed for the readiness: at ``p`` (ENU), or silent (None)."""

    def __init__(self, p=(0.0, 0.0, 0.0)) -> None:
        self.p, self.stats = p, {}

    def sample(self, vehicle_time_s, now_mono_s):
        from apf_gcs.flight.targets import TargetSample

        return None if self.p is None else TargetSample(self.p, (0.0, 0.0, 0.0))


def ready_vehicle(external_pose: bool = False, nav: dict | None = None, pose=None, **heartbeat) -> Readiness:
    """A vehicle that has shown everything a flight needs (a GPS flight's, unless ``nav`` says otherwise; with
    ``external_pose``, a pose feed where its estimate is, or ``pose``)."""
    r = Readiness(1, pose=(pose or Pose()) if external_pose else None)
    hb = dict(mav_type=mavlink.MAV_TYPE_QUADROTOR, autopilot=ARDUPILOT, custom_mode=STABILIZE, armed=False,
              system_status=STANDBY)
    hb.update(heartbeat)
    for ev in (tm.Heartbeat(**hb), tm.SysStatus(True), tm.EstimatorStatus(True),
               tm.LocalPosition(1000, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), tm.AutopilotVersion((4 << 24) | (7 << 16)),
               tm.ParamValue("GUID_TIMEOUT", 3.0), tm.ParamValue("FS_GCS_ENABLE", 0.0),
               tm.ParamValue("DISARM_DELAY", 10.0), tm.ParamValue("FENCE_ENABLE", 1.0),
               tm.ParamValue("FENCE_RADIUS", 30.0), tm.ParamValue("FENCE_ALT_MAX", 100.0),
               *(tm.ParamValue(k, v) for k, v in (GPS_NAV if nav is None else nav).items())):
        r.handle(ev, 1, NOW)
    return r


def states(r: Readiness, now: float = NOW) -> dict[str, tuple[str, str]]:
    return {row.item: (row.state, row.detail) for row in r.rows(now, rate_hz=20.0)}


def test_that_a_vehicle_that_shows_everything_is_ready():
    r = ready_vehicle()
    assert r.ready(NOW, 20.0) and r.complete(optional_too=True)
    s = states(r)
    assert s["autopilot"] == (OK, "ArduPilot 4.7.0-dev")
    assert s["GUID_TIMEOUT"][0] == OK and s["GUID_TIMEOUT"][1].startswith("3 s")
    assert s["FS_GCS_ENABLE"] == (INFO, "0 (off: losing the ground link triggers nothing)")
    assert s["mode"] == (INFO, "STABILIZE now; the flight uses GUIDED, BRAKE and LAND")
    assert s["autopilot fence"] == (INFO, "radius 30 m, ceiling 100 m")
    assert s["battery"] == (INFO, "not reported (SYS_STATUS battery_remaining -1): the battery rule cannot act")


def test_that_the_autopilots_fence_and_the_battery_are_shown_against_what_the_flight_holds_to():
    from apf_gcs.core.envelope import BatteryRule
    from apf_gcs.core.fence import Fence

    r = Readiness(1, battery=BatteryRule(land_pct=20.0), fence=Fence(radius_m=50.0))
    for ev in (tm.Heartbeat(2, ARDUPILOT, 0, False, STANDBY), tm.SysStatus(True, 12.0, 10.9),
               tm.ParamValue("FENCE_ENABLE", 1.0), tm.ParamValue("FENCE_RADIUS", 30.0),
               tm.ParamValue("FENCE_ALT_MAX", 0.0)):
        r.handle(ev, 1, NOW)
    s = states(r)
    assert s["battery"] == (NOT_READY, "12 %, 10.90 V: below --battery-land 20 %")
    assert s["autopilot fence"] == (INFO, "radius 30 m; apf-gcs's (50 m, ceiling 30 m) is larger: the autopilot's "
                                          "acts first")
    r.handle(tm.ParamValue("FENCE_ENABLE", 0.0), 1, NOW)
    assert states(r)["autopilot fence"][1].startswith("off (FENCE_ENABLE 0)")


@pytest.mark.parametrize("spoil, item, detail", [
    (lambda r: r.handle(tm.Heartbeat(2, ARDUPILOT, 0, False, BOOT), 1, NOW), "system status", "BOOT"),
    (lambda r: r.handle(tm.Heartbeat(2, ARDUPILOT, 0, True, STANDBY), 1, NOW), "disarmed", "armed"),
    (lambda r: (r.handle(tm.SysStatus(False), 1, NOW), r.handle(tm.StatusText(3, "PreArm: Compass not calibrated"),
                                                                1, NOW)),
     "pre-arm checks", "failing (SYS_STATUS): PreArm: Compass not calibrated"),
    (lambda r: r.handle(tm.EstimatorStatus(False), 1, NOW), "estimator", "no absolute position"),
    (lambda r: r.handle(tm.ParamValue("GUID_TIMEOUT", 0.1), 1, NOW), "GUID_TIMEOUT", "0.1 s"),
    (lambda r: r.v.params.pop("GUID_TIMEOUT"), "GUID_TIMEOUT", "no answer"),
    (lambda r: r.handle(tm.Heartbeat(mavlink.MAV_TYPE_FIXED_WING, ARDUPILOT, 0, False, STANDBY), 1, NOW),
     "vehicle", "FIXED_WING: apf-gcs flies multicopters"),
])
def test_that_each_missing_item_is_not_ready_and_says_what(spoil, item, detail):
    r = ready_vehicle()
    spoil(r)
    state, text = states(r)[item]
    assert state == NOT_READY and detail in text, text
    assert not r.ready(NOW, 20.0)


def test_that_a_stale_position_and_another_autopilot_are_not_ready():
    assert states(ready_vehicle(), NOW + 5.0)["position estimate"] == (NOT_READY, "no LOCAL_POSITION_NED")
    other = ready_vehicle(autopilot=mavlink.MAV_AUTOPILOT_GENERIC)
    assert states(other)["autopilot"][0] == NOT_READY and not other.ready(NOW, 20.0)


def test_that_other_components_and_stations_do_not_speak_for_the_autopilot():
    r = ready_vehicle()
    r.handle(tm.Heartbeat(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, True, BOOT), 1, NOW)
    r.handle(tm.Heartbeat(mavlink.MAV_TYPE_QUADROTOR, ARDUPILOT, 0, True, BOOT), 42, NOW)  # another component
    assert r.ready(NOW, 20.0)


def test_that_external_navigation_is_shown_and_needed_only_with_a_vehicle_pose():
    # a GPS set-up: information for a GPS flight, NOT READY for one on --vehicle-pose, naming each parameter
    assert states(ready_vehicle())["external navigation"][0] == INFO and ready_vehicle().ready(NOW, 20.0)
    r = ready_vehicle(external_pose=True)
    state, text = states(r)["external navigation"]
    assert state == NOT_READY and not r.ready(NOW, 20.0)
    assert "VISO_TYPE 1 (MAVLink: VISION_POSITION_ESTIMATE) (now 0)" in text
    assert "EK3_SRC1_POSXY 6 (ExternalNav) (now 3)" in text and "EK3_SRC1_POSZ" not in text  # (baro is fine)
    # docs/params/ardupilot-indoors.parm's values: ready
    from apf_gcs.testing.mocap import indoor_params

    indoor = {k: v for k, v in indoor_params("ardupilot").items() if k in GPS_NAV}
    r = ready_vehicle(external_pose=True, nav=indoor)
    assert states(r)["external navigation"][0] == OK and r.ready(NOW, 20.0)
    # the pose itself: forwarded while the check listens, and taken by the estimate (within 0.5 m), or not
    assert states(r)["vehicle pose"] == (OK, "east 0.00, north 0.00, up 0.00 m; its estimate 0.00 m from it")
    far = ready_vehicle(external_pose=True, nav=indoor, pose=Pose((0.6, 0.0, 0.0)))
    assert states(far)["vehicle pose"] == (NOT_READY, "east 0.60, north 0.00, up 0.00 m; its estimate 0.60 m from "
                                                      "it (at most 0.5 m: the EKF has not taken it)")
    silent = ready_vehicle(external_pose=True, nav=indoor, pose=Pose(None))
    assert states(silent)["vehicle pose"] == (NOT_READY, "no sample from --vehicle-pose") and not silent.ready(NOW, 20)
    # not answered: not ready with a pose, said either way
    r = ready_vehicle(external_pose=True, nav={})
    assert states(r)["external navigation"] == (NOT_READY, "VISO_TYPE/EK3_SRC1_POSXY/EK3_SRC1_VELXY/EK3_SRC1_POSZ: "
                                                           "no answer to PARAM_REQUEST_READ")


def test_that_px4s_vision_bits_are_read_as_bits():
    from apf_gcs.mavlink.autopilots import PX4

    assert PX4.extnav_missing({"EKF2_EV_CTRL": 15.0, "EKF2_HGT_REF": 3.0}) == []
    assert PX4.extnav_missing({"EKF2_EV_CTRL": 4.0, "EKF2_HGT_REF": 0.0}) == [
        "EKF2_EV_CTRL with bits 0 and 1 (horizontal and vertical position) (now 4)",
        "EKF2_HGT_REF 3 (vision) or 1 (baro) (now 0)"]
    assert PX4.extnav_missing({"EKF2_EV_CTRL": 3.0}) is None


def test_that_px4s_integer_parameters_are_read_from_their_bytes_and_ardupilots_as_floats():
    # PX4 sends an INT32 parameter's bits in PARAM_VALUE's float (GF_ACTION 0 is 0.0, but 3 is 4.2e-45);
    # ArduPilot casts its integers to the float
    import struct

    three_bits = struct.unpack("<f", struct.pack("<i", 3))[0]
    px4 = Readiness(1, pose=Pose())
    px4.handle(tm.Heartbeat(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, False, STANDBY), 1, NOW)
    px4.handle(tm.ParamValue("EKF2_EV_CTRL", three_bits, mavlink.MAV_PARAM_TYPE_INT32), 1, NOW)
    px4.handle(tm.ParamValue("COM_OF_LOSS_T", 1.5, mavlink.MAV_PARAM_TYPE_REAL32), 1, NOW)
    assert px4.v.params["EKF2_EV_CTRL"] == 3.0 and px4.v.params["COM_OF_LOSS_T"] == 1.5
    ap = ready_vehicle()
    ap.handle(tm.ParamValue("VISO_TYPE", 1.0, mavlink.MAV_PARAM_TYPE_INT8), 1, NOW)
    assert ap.v.params["VISO_TYPE"] == 1.0
