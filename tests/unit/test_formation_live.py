"""The live formation's hub (flight/formation.py) with stand-in flights, and the formation command's
bad input: one world frame from the vehicles' homes, one clock started once every vehicle tracks, each
vehicle's slot in its own frame with the others as its obstacles, and the target stopped for a loss."""

from __future__ import annotations

import asyncio
import math
from types import SimpleNamespace

import pytest

from apf_gcs.core import frames
from apf_gcs.core.formation import FormationParams
from apf_gcs.core.mission import compile_mission
from apf_gcs.flight.formation import FormationHub, SlotTarget
from apf_gcs.flight.targets import TargetBase
from apf_gcs.mavlink.telemetry import HomePosition
from apf_gcs.tools.cli import main

HOME = (-35.363261, 149.165230, 584.0)


def test_a_local_frame_origin_and_its_offset_on_an_asymmetric_case():
    # home 3 m east and 7 m south of the reference, and itself at local (n 1, e -2, d 0.5) of its own frame:
    # that frame's origin is 1 m south, 2 m east of home and 0.5 m above it
    lat, lon, alt = frames.ned_to_geodetic((-7.0, 3.0, 0.0), *HOME)
    origin = frames.local_origin(lat, lon, alt, (1.0, -2.0, 0.5))
    assert frames.origin_offset_enu_m(origin, HOME) == pytest.approx((5.0, -8.0, 0.5), abs=1e-5)
    assert frames.origin_offset_enu_m(HOME, origin) == pytest.approx((-5.0, 8.0, -0.5), abs=1e-5)


def vehicle(position_enu_m, home_ne_m=(0.0, 0.0)):
    """A stand-in flight: its position in its own frame, its home (= its origin) so far from HOME."""
    lat, lon, alt = frames.ned_to_geodetic((home_ne_m[0], home_ne_m[1], 0.0), *HOME)
    return SimpleNamespace(v=SimpleNamespace(position_enu_m=position_enu_m, steer_velocity_enu_m_s=(0.0, 0.0, 0.0),
                                             home=HomePosition(lat, lon, alt)))


def hub(speedup=1.0, hold_s=10.0):
    traj = compile_mission({"start_m": [0, 0, 1.5], "start_delay_s": 0, "duration_s": 60, "speed_m_s": 1.0,
                            "path": [{"line": {"to_m": [60, 0]}}]})
    h = FormationHub(traj, [(0.0, 0.0, 0.0), (0.0, 3.0, 0.0)], FormationParams(min_separation_m=1.0, frame="enu"),
                     speedup, hold_s=hold_s, reference=HOME)
    # vehicle 1 booted at the reference, vehicle 2 with its home 4 m north and 1 m east of it: each is on
    # the ground at its own origin
    h.members[0].flight, h.members[1].flight = vehicle((0.0, 0.0, 0.0)), vehicle((0.0, 0.0, 0.0), (4.0, 1.0))
    return h


def test_each_vehicle_gets_its_slot_in_its_own_frame_with_the_other_as_its_obstacle():
    h = hub()
    assert [m.origin_enu_m for m in h.members] == [None, None]
    s2 = h.sample(1, now=100.0)
    assert h.members[1].origin_enu_m == pytest.approx((1.0, 4.0, 0.0), abs=1e-6)
    # its slot (0, 3) in the world is (-1, -1) in its own frame; the target waits (no clock yet)
    assert s2.position_enu_m == pytest.approx((-1.0, -1.0, 1.5), abs=1e-6) and s2.velocity_enu_m_s == (0, 0, 0)
    (other,) = s2.others  # vehicle 1, at the world's origin: (-1, -4) in vehicle 2's frame
    assert other.name == "vehicle 1" and other.center_m == pytest.approx((-1.0, -4.0, 0.0), abs=1e-6)
    assert other.margin_m == 1.0
    assert h.sample(0, now=100.0).position_enu_m == pytest.approx((0.0, 0.0, 1.5))
    assert h.mission_time_s(100.0) == 0.0
    # the mission's frame (its obstacles) is 1 m west and 4 m south of vehicle 2's origin: placed there
    assert s2.mission_origin_enu_m == pytest.approx((-1.0, -4.0, 0.0), abs=1e-6)
    assert h.sample(0, now=100.0).mission_origin_enu_m == pytest.approx((0.0, 0.0, 0.0))


def test_the_other_vehicle_is_carried_on_by_its_velocity_padded_by_accuracy_and_shares_only_while_it_tracks():
    h = hub(speedup=2.0)
    v1, v2 = h.members[0].flight.v, h.members[1].flight.v
    v1.position_rx_s, v2.position_rx_s = 100.0, 99.9  # vehicle 2's newest position is 0.1 s old: 0.2 s of its own
    v2.steer_velocity_enu_m_s = (1.0, -2.0, 0.0)
    v1.horiz_accuracy_m, v2.horiz_accuracy_m = 0.3, 0.4
    (other,) = h.sample(0, now=100.0).others
    # it was at (1, 4) in the world frame (vehicle 1's), and has flown on 0.2 s at (1, -2) m/s since
    assert other.center_m == pytest.approx((1.2, 3.6, 0.0), abs=1e-6)
    # the minimum separation, grown for the filter by the two accuracies, independent: hypot(0.3, 0.4)
    assert other.margin_m == 1.0 and other.pad_m == pytest.approx(0.5)
    assert other.share == 1.0  # vehicle 2 is not tracking (it takes off): vehicle 1 keeps all the bound
    h.watch(100.0, [True, True], [None, None])
    assert h.sample(0, now=100.0).others[0].share == 0.5  # both track: each keeps half
    h.watch(100.0, [True, True], [None, "link lost"])
    assert h.sample(0, now=100.0).others[0].share == 1.0
    v2.position_rx_s = 99.0  # 2 s of vehicle time old: a lost link's, where it was last seen (not carried on)
    assert h.sample(0, now=100.0).others[0].center_m == pytest.approx((1.0, 4.0, 0.0), abs=1e-6)
    v1.horiz_accuracy_m, v2.horiz_accuracy_m = math.nan, 5.0  # not reported, and at most MAX_PAD_M
    assert h.sample(0, now=100.0).others[0].pad_m == pytest.approx(1.0)


def test_the_clock_starts_once_every_vehicle_tracks_and_runs_at_the_speed_up():
    h = hub(speedup=4.0)
    h.watch(10.0, [True, False], [None, None])
    assert h.t0_mono is None and not h.running
    h.watch(11.0, [True, True], [None, None])
    assert h.running and h.mission_time_s(13.0) == pytest.approx(8.0)
    target = SlotTarget(h, 0)
    s = target.sample(0.0, 13.0)  # 8 s of mission along the line at 1 m/s
    assert s.position_enu_m == pytest.approx((8.0, 0.0, 1.5)) and s.velocity_enu_m_s == pytest.approx((1.0, 0, 0))
    assert target.lookahead(0.0, 2.0)[0] == pytest.approx((10.0, 0.0, 1.5))
    assert not h.complete(20.0) and h.complete(26.0)  # 60 s of mission at 4x: 15 s of wall after 11


def test_a_lost_vehicle_stops_the_target_and_the_others_hold_for_hold_s():
    h = hub(speedup=2.0, hold_s=10.0)
    h.watch(0.0, [True, True], [None, None])
    before = h.sample(0, now=3.0).position_enu_m  # 6 s of mission
    h.watch(3.0, [True, True], [None, "link lost"])
    assert [m.lost for m in h.members] == [None, "link lost"] and not h.running
    later = h.sample(0, now=50.0)
    assert later.position_enu_m == pytest.approx(before) and later.velocity_enu_m_s == (0.0, 0.0, 0.0)
    assert later.others[0].name == "vehicle 2"  # where it was last seen: still kept clear of
    assert not h.held_long_enough(7.9) and h.held_long_enough(8.0)  # 10 s of the vehicles' at 2x
    assert not h.complete(1000.0)
    assert h.summary()["lost"] == [{"vehicle": 2, "why": "link lost"}]


class EndsAtOnce:
    """A stand-in for formation_live.Vehicle whose flight ends with ``why`` as soon as it runs."""

    def __init__(self, why: str, code: int) -> None:
        self.why, self.code, self.tracking = why, code, True
        self.ended: str | None = None
        self.session = SimpleNamespace(flight=SimpleNamespace(ending=None, outcome=None))

    async def run(self) -> int:
        await asyncio.sleep(0)
        self.ended = self.why
        self.session.flight.outcome = self.why
        return self.code


def test_vehicles_that_all_end_between_two_looks_of_the_conductor_are_seen_ending():
    # a feed's target lost: each flight holds, then ends "target lost" on its own timer, and on a loaded
    # machine all of them within one of the conductor's periods (CI saw it on ArduCopter SITL): the
    # formation still knows why each ended, so it ends "target lost" and not as vehicle 1's failure
    from apf_gcs.tools.formation_live import conduct

    h = hub()
    vehicles = [EndsAtOnce("target lost (no fresh target sample for 5 s)", 6) for _ in h.members]
    assert asyncio.run(conduct(h, vehicles)) == [6, 6]
    assert [m.lost for m in h.members] == ["target lost (no fresh target sample for 5 s)"] * 2


def test_the_separation_log_counts_the_time_two_vehicles_were_nearer_than_the_minimum():
    h = hub()
    h.watch(0.0, [True, True], [None, None])
    h.members[1].flight.v.position_enu_m = (-1.0, -3.5, 0.0)  # 0.5 m from vehicle 1, in the world
    for k in range(11):
        h.aims(0.1 * k)
    s = h.summary()
    assert s["min_separation_m"] == pytest.approx(0.5, abs=1e-6) and s["inside_separation_s"] == pytest.approx(1.0)


class StandInFeed(TargetBase):
    """A feed's target source: fresh while ``p`` is set (world frame), as the stream asks it."""

    name = "lps"

    def __init__(self):
        self.p, self.v, self.stats, self.homes = None, (0.0, 0.0, 0.0), {"accepted": 0}, []

    def sample(self, vehicle_time_s, now_mono_s):
        from apf_gcs.flight.targets import TargetSample

        return None if self.p is None else TargetSample(self.p, self.v)

    def set_home(self, lat_deg, lon_deg, alt_m):
        self.homes.append((lat_deg, lon_deg, alt_m))


def test_a_feeds_target_the_slots_follow_its_samples_and_course_without_a_look_ahead_and_stale_is_no_sample():
    h = hub()
    h.feed = feed = StandInFeed()
    assert h.sample(0, now=1.0) is None  # no sample yet: the flight's own target-lost reaction (it holds)
    feed.p, feed.v = (10.0, -2.0, 1.0), (0.0, 1.0, 0.0)  # heading north
    h.watch(2.0, [True, True], [None, None])
    s2 = h.sample(1, now=3.0)  # the slot (0, 3) ENU about the feed's target, in vehicle 2's frame (origin (1, 4))
    assert s2.position_enu_m == pytest.approx((10.0 - 1.0, 1.0 - 4.0, 1.0), abs=1e-6)
    assert s2.velocity_enu_m_s == pytest.approx((0.0, 1.0, 0.0))
    assert feed.homes == [HOME]  # global positions (a MAVLink target) about the world frame's origin
    assert SlotTarget(h, 0).lookahead is None  # its future is not known: the preview law estimates
    assert not h.complete(1e6)  # no duration but --duration's
    feed.p = None
    assert h.sample(0, now=3.5) is None and h.summary()["target_stats"] == {"accepted": 0}


def test_a_lost_vehicle_holds_the_slots_about_where_the_feeds_target_was():
    h = hub()
    h.feed = feed = StandInFeed()
    feed.p, feed.v = (5.0, 0.0, 1.0), (1.0, 0.0, 0.0)
    h.watch(0.0, [True, True], [None, None])
    h.sample(0, now=1.0)
    h.watch(1.5, [True, True], [None, "link lost"])
    feed.p = (9.0, 0.0, 1.0)  # the target drives on; the formation does not
    held = h.sample(0, now=2.0)
    assert held.position_enu_m == pytest.approx((5.0, 0.0, 1.0)) and held.velocity_enu_m_s == (0.0, 0.0, 0.0)


@pytest.mark.parametrize(("args", "says"), [
    ([], "a mission file"),
    (["circle"], "no formation: block"),
    (["figure_eight_three", "--connect", "udpin:127.0.0.1:14550"], "3 slots and 1 --connect"),
    (["figure_eight_three", "--sysids", "1,2,x"], "--sysids: a comma-separated list"),
    (["figure_eight_three", "--sysids", "1,2,300"], "system ids are 1..255"),
    (["figure_eight_three", "--sysids", "1,2"], "2 system ids for 3 vehicles"),
    (["figure_eight_three", "--formation-hold", "nan"], "--formation-hold: seconds >= 0"),
    (["figure_eight_three", "--end", "land-on-target"], "no pad to land on"),
    (["figure_eight_three", "--connect"], "--connect needs a value"),
    (["figure_eight_three", "--target", "mavlink:2", "--target-sysid", "3"], "give the MAVLink target's sysid once"),
    (["figure_eight_three", "--vehicle-pose", "lps:127.0.0.1:15001"], "--vehicle-pose: a formation"),
])
def test_bad_formation_input_is_a_one_line_error(capsys, args, says):
    assert main(["formation", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("apf-gcs: error: ") and says in err[0], err


def test_home_position_decodes_home_in_the_local_frame_and_a_nan_is_zero():
    from apf_gcs.mavlink.decode import decode
    from apf_gcs.mavlink.dialect import mavlink

    msg = mavlink.MAVLink_home_position_message(-353632610, 1491652300, 584000, 1.5, -2.0, math.nan,
                                                [1, 0, 0, 0], 0, 0, 0, 0)
    ev = decode(msg)
    assert isinstance(ev, HomePosition) and ev.local_ned_m == (1.5, -2.0, 0.0)
    assert (ev.lat_deg, ev.lon_deg, ev.alt_m) == pytest.approx((-35.363261, 149.16523, 584.0))


def test_the_hub_imports_the_assignment_before_any_flight_needs_it():
    # scipy.optimize takes 0.5-1 s to import: in the first setpoint's period that stalled the stream past
    # PX4's offboard timeout. Made when the hub is, before any link opens.
    import subprocess
    import sys

    code = ("import sys; from apf_gcs.flight.formation import FormationHub; assert 'scipy.optimize' not in "
            "sys.modules; from apf_gcs.core.mission import compile_mission; from apf_gcs.core.formation import "
            "FormationParams; t = compile_mission({'start_m': [0, 0, 1], 'duration_s': 5, 'path': "
            "[{'hold': {'duration_s': 5}}]}); FormationHub(t, [(0, 0, 0)], FormationParams()); "
            "assert 'scipy.optimize' in sys.modules")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr


def test_formation_help_exits_0_and_names_its_own_flags(capsys):
    with pytest.raises(SystemExit) as done:
        main(["formation", "--help"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: apf-gcs formation") and all(f in out for f in (
        "MISSION", "--connect URL", "--sysids", "--formation-hold", "--duration", "--speedup"))


def test_a_formations_end_names_a_separation_entered_even_when_the_feeds_target_was_lost_after():
    from apf_gcs.tools.formation_live import formation_end

    fine = [{"vehicle": k, "exit_code": 6, "end_reason": "target lost"} for k in (1, 2, 3)]
    target_lost = [(f"vehicle {k}", "target lost (no fresh target sample for 5 s)") for k in (1, 2, 3)]
    # two vehicles 0.59 s inside the minimum, then the feed went silent: the breach is the end said (exit 12)
    reason, code, error = formation_end(target_lost, True, 0.586, 1.0, fine)
    assert (reason, code) == ("separation entered", 12)
    assert error == "two vehicles were nearer than 1 m for 0.59 s; then the target was lost"
    # the feed's target lost with the minimum kept: exit 6, as a single flight ends
    assert formation_end(target_lost, True, 0.0, 1.0, fine)[:2] == ("target lost", 6)
    # a mission's target is never "lost" by the feed: a vehicle lost breaks the formation, before all else
    broken = formation_end([("vehicle 2", "link lost")], False, 0.586, 1.0, fine)
    assert broken == ("formation broken: vehicle 2: link lost", 13, "formation broken: vehicle 2: link lost")
    done = [{"vehicle": k, "exit_code": 0, "end_reason": "formation complete"} for k in (1, 2)]
    assert formation_end([], False, 0.0, 1.0, done) == ("formation complete", 0, None)
    worst = [done[0], {"vehicle": 2, "exit_code": 9, "end_reason": "battery low", "error": "battery 14 %"}]
    assert formation_end([], False, 0.0, 1.0, worst) == ("vehicle 2: battery low", 9, "battery 14 %")
