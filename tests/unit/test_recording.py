"""The flight's Rerun recording (tools/recording.py): what a flight's rows, lines and scene become in
flight.rrd, read back with Rerun's own reader; a full queue drops frames, never blocks; --view without the
extra is a one-line error."""

import math
from collections import Counter

import pytest

from apf_gcs.core.errors import ConfigError
from apf_gcs.core.fence import Fence
from apf_gcs.core.shapes import Circle, Extrusion, Sphere
from apf_gcs.flight.session import LIVE_COLUMNS
from apf_gcs.tools import live, recording

rerun = pytest.importorskip("rerun", reason="the view extra (rerun-sdk) is not installed: pip install '.[view]'")


def rows_per_entity(path) -> Counter:
    from rerun.chunk import RrdReader

    counts: Counter = Counter()
    for chunk in RrdReader(path).store().stream().to_chunks():  # (.store() reads the footer close() added)
        counts[str(chunk.entity_path)] += chunk.num_rows
    return counts


def a_row(k: int) -> list:
    values = dict.fromkeys(LIVE_COLUMNS, 0.0)
    values.update(vehicle_time_ms=1000.0 + 50.0 * k, drone_e_m=0.1 * k, drone_n_m=2.0, drone_u_m=1.5,
                  drone_ve_m_s=2.0, target_e_m=0.1 * k + 0.3, target_n_m=2.0, target_u_m=1.5, vc_e_m_s=1.0,
                  error_m=0.3, sp_sent=1.0, drone_yaw_enu_rad=math.nan if k == 3 else 0.5)
    return [values[c] for c in LIVE_COLUMNS]


def messages_per_topic(path) -> Counter:
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        return Counter(channel.topic for _, channel, _ in make_reader(fh).iter_messages())


def test_that_a_flights_rows_lines_and_scene_are_in_its_rrd_and_its_mcap(tmp_path):
    pytest.importorskip("foxglove", reason="the view extra (foxglove-sdk) is not installed: pip install '.[view]'")
    rec = recording.Recording(tmp_path / "flight.rrd", name="test", mcap_path=tmp_path / "flight.mcap")
    ch = rec.channel()
    ch.scene([(0.0, 0.0, 1.0), (1.0, 0.0, 1.0)], Fence(radius_m=10.0).at(1.0, 2.0),
             (Sphere((3.0, 0.0, 1.0), 0.5), Extrusion(Circle(0.0, 5.0, 0.2), ceiling_m=3.0)))
    for k in range(40):
        ch.row(LIVE_COLUMNS, a_row(k))
    ch.event("tracking")
    ch.event("warning: the pose's delay ...")
    said = rec.close()
    assert said["logged"] == 43 and said["dropped"] == 0 and said["rrd_footer"], said
    counts = rows_per_entity(tmp_path / "flight.rrd")
    assert counts["/world/trail"] == 4  # twice a vehicle second, over 2 s
    for entity in ("/world/vehicle", "/world/target", "/world/velocity", "/plots/error_m",
                   "/plots/speed_m_s", "/plots/height_m", "/status/setpoints_hz"):
        assert counts[entity] == 40, (entity, counts)
    assert counts["/events"] == 2
    for entity in ("/world/path", "/world/fence", "/world/obstacles/0", "/world/obstacles/1"):
        assert counts[entity] == 1, (entity, counts)
    topics = messages_per_topic(tmp_path / "flight.mcap")  # Foxglove's schemas, read with the mcap package
    assert topics == {"/vehicle/pose": 40, "/vehicle/target": 40, "/vehicle/scalars": 40, "/vehicle/events": 2}
    # a CSV's row has no tilt: the vehicle turned about up by its heading (0.5 rad; row 3's is NaN: none)
    from rerun.chunk import RrdReader

    quats = [q[0] for chunk in RrdReader(tmp_path / "flight.rrd").stream().to_chunks()
             if str(chunk.entity_path) == "/world/vehicle"
             for q in chunk.to_record_batch().column("Transform3D:quaternion").to_pylist()]
    assert len(quats) == 40 and quats[0] == pytest.approx([0.0, 0.0, math.sin(0.25), math.cos(0.25)], abs=1e-6)
    assert quats[3] == pytest.approx([0.0, 0.0, 0.0, 1.0], abs=1e-9)


def test_that_a_full_queue_drops_frames_and_counts_them(tmp_path, monkeypatch):
    monkeypatch.setattr(recording, "QUEUE_FRAMES", 5)
    rec = recording.Recording(None, name="full")
    ch = rec.channel()
    blocked = __import__("threading").Event()
    rec.put((ch, "event", "first"))  # the worker takes it, then waits on the lock below
    monkeypatch.setattr(ch, "_log_event", lambda payload: blocked.wait(5.0))
    for k in range(50):
        ch.event(f"line {k}")
    assert rec.dropped >= 40  # never a wait: the session's thread goes on
    blocked.set()
    assert rec.close()["dropped"] >= 40


def test_that_view_without_the_extra_is_a_one_line_error_naming_the_install(tmp_path, monkeypatch):
    monkeypatch.setattr(live, "available", lambda: False)
    with pytest.raises(ConfigError, match=r"^--view web needs Rerun's viewer: pip install 'apf-gcs\[view\]'$"):
        live.open_recording("web", "127.0.0.1", tmp_path, "circle")
    assert live.open_recording("none", "127.0.0.1", tmp_path, "circle") is None  # no viewer asked: no recording


@pytest.mark.parametrize(("name", "data", "said"), [
    ("g.tlog", bytes(range(256)) * 20, "no LOCAL_POSITION_NED in this tlog: nothing to show"),
    ("g.csv", b"a,b\n1,2\n", "not a flight's CSV (its header lacks apf-gcs's columns)"),
    ("g.rrd", b"\x42\xdc\xfe\xb1" * 100, "not a Rerun recording"),
    ("g.txt", b"hello", "not a .rrd, .csv or .tlog"),
])
def test_that_view_of_a_file_that_is_no_flight_is_a_one_line_error(tmp_path, name, data, said):
    from apf_gcs.tools import replay

    path = tmp_path / name
    path.write_bytes(data)
    with pytest.raises(ConfigError) as exc:
        replay.cmd_view([str(path), "--out", str(tmp_path / "out.rrd")])
    assert str(exc.value) == f"{path}: {said}"


def test_that_a_landings_rows_show_the_measured_attitude_the_battery_and_the_pad_with_its_gate(tmp_path):
    from rerun.chunk import RrdReader

    from apf_gcs.core import frames
    from apf_gcs.core.landing import LandingParams
    from apf_gcs.flight.shown import RECORDED_COLUMNS

    rec = recording.Recording(tmp_path / "flight.rrd", name="landing")
    ch = rec.channel()
    ch.scene([], Fence(radius_m=10.0), (), LandingParams(pad_radius_m=0.75))
    for k in range(20):  # facing north-east (ENU yaw 45 deg), right side down 0.1 rad, nose up 0.2 rad
        row = dict(zip(LIVE_COLUMNS, a_row(k), strict=True)) | {"drone_yaw_enu_rad": math.pi / 4}
        ch.row(RECORDED_COLUMNS, [row[c] for c in LIVE_COLUMNS] + [0.1, 0.2, 80.0 - k])
    assert rec.close()["dropped"] == 0
    counts = rows_per_entity(tmp_path / "flight.rrd")
    assert counts["/world/pad/deck"] == 1 and counts["/world/pad/gate"] == 1, counts
    assert counts["/world/pad"] == 20 and counts["/status/battery_pct"] == 20, counts
    want = frames.attitude_ned_frd_to_enu_flu(0.1, 0.2, frames.yaw_enu_to_ned(math.pi / 4))
    for chunk in RrdReader(tmp_path / "flight.rrd").stream().to_chunks():
        if str(chunk.entity_path) == "/world/vehicle":
            rb = chunk.to_record_batch()
            q = rb.column("Transform3D:quaternion").to_pylist()[0][0]  # Rerun's (x, y, z, w)
            assert q == pytest.approx([want[1], want[2], want[3], want[0]], abs=1e-6), q
            break
    else:
        raise AssertionError("no /world/vehicle in the recording")


def test_that_rows_of_the_vehicle_alone_show_it_and_its_trail_but_no_target(tmp_path):
    # the take-off's and the end's rows (flight/session.py's _record_pose): the target and the commands NaN
    pytest.importorskip("foxglove", reason="the view extra (foxglove-sdk) is not installed: pip install '.[view]'")
    rec = recording.Recording(tmp_path / "flight.rrd", name="test", mcap_path=tmp_path / "flight.mcap")
    ch = rec.channel()
    for k in range(30):
        row = dict(zip(LIVE_COLUMNS, a_row(k), strict=True))
        if k < 20:  # climbing, before the track
            row.update({c: math.nan for c in LIVE_COLUMNS if c.startswith(("target_", "v_", "vc_", "sp_", "cmd_"))},
                       error_m=math.nan, sp_sent=0.0)
        ch.row(LIVE_COLUMNS, [row[c] for c in LIVE_COLUMNS])
    said = rec.close()
    assert said["dropped"] == 0, said
    counts = rows_per_entity(tmp_path / "flight.rrd")
    assert counts["/world/vehicle"] == 30 and counts["/plots/height_m"] == 30 and counts["/world/trail"] >= 2
    assert counts["/world/target"] == 10 and counts["/world/velocity"] == 10 and counts["/plots/error_m"] == 10
    assert messages_per_topic(tmp_path / "flight.mcap")["/vehicle/target"] == 10
