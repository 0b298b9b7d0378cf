"""The asyncio adapter's own rules, beside the machine's: what a wake-up of the
reader carries out, and a real UDP link's batches."""

import asyncio
import math

from apf_gcs.mavlink.dialect import mavutil

from apf_gcs.flight.machine import FlightConfig, SendCommand, SendHeartbeat, SendVelocity
from apf_gcs.mavlink.link import Link
from apf_gcs.flight.session import Session
from apf_gcs.testing.fakevehicle import StillTarget
from apf_gcs.testing.procs import free_udp_port


class RecordingLink:
    """What the adapter sends, in order, through the link's parts (``setpoints``, ``commands``)."""

    def __init__(self) -> None:
        self.sent: list[tuple] = []
        self.tlog = None
        self.setpoints, self.commands = self, self

    def velocity_ned(self, sysid, t_ms, v, yaw_rate, compid):
        self.sent.append(("velocity", t_ms))

    def send(self, sysid, compid, command, params, confirmation):
        self.sent.append(("command", command))

    def heartbeat(self):
        self.sent.append(("heartbeat",))


def test_that_a_backlog_sends_only_its_newest_setpoint_and_every_command():
    s = Session(RecordingLink(), FlightConfig(), StillTarget(), status_line=False)
    s.flight.outbox = [SendVelocity(100, (1.0, 0.0, 0.0), 0.0), SendCommand("X", 176, (0,) * 7, 0),
                       SendVelocity(150, (2.0, 0.0, 0.0), 0.0), SendHeartbeat(),
                       SendVelocity(200, (3.0, 0.0, 0.0), 0.0)]
    s.on_batch_end()
    assert s.link.sent == [("command", 176), ("heartbeat",), ("velocity", 200)]
    assert s.stats["setpoints_superseded"] == 2
    # the stop's repeated setpoints are of one moment: all go out
    s.flight.outbox = [SendVelocity(300, (1.0, 0.0, 0.0), 0.0)] + [SendVelocity(350, (0.0, 0.0, 0.0), 0.0)] * 3
    s.on_batch_end()
    assert s.link.sent[-3:] == [("velocity", 350)] * 3 and ("velocity", 300) not in s.link.sent
    # a tick's actions (no backlog) all go out
    s.flight.outbox = [SendVelocity(250, (0.0, 0.0, 0.0), 0.0), SendVelocity(260, (0.0, 0.0, 0.0), 0.0)]
    s.execute()
    assert s.link.sent[-2:] == [("velocity", 250), ("velocity", 260)]


def test_that_a_drain_reads_the_whole_backlog_then_ends_the_batch_once():
    port = free_udp_port()
    link = asyncio.run(Link.open(f"udpin:127.0.0.1:{port}"))
    sender = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    try:
        for i in range(50):
            sender.mav.local_position_ned_send(i * 20, 1.0, 2.0, -3.0, 0.0, 0.0, 0.0)
        got, batches = [], []
        link.add_listener(lambda r: got.append(r.msg.time_boot_ms), lambda: batches.append(len(got)))
        for _ in range(200):  # datagrams are in the socket once sent; read until all 50 are in
            link.drain()
            if len(got) == 50:
                break
        assert got == [i * 20 for i in range(50)]
        assert batches and batches[-1] == 50 and len(batches) <= len(set(batches))  # one end per non-empty read
    finally:
        sender.close()
        link.conn.close()


class SceneRecorder:
    """What the session hands a recording, in order (``flight/session.py``'s Recorder)."""

    def __init__(self) -> None:
        self.calls: list[str] = []
        self.rows: list[dict] = []

    def row(self, columns, values) -> None:
        self.calls.append("row")
        self.rows.append(dict(zip(columns, values, strict=True)))

    def event(self, text, t_s=None) -> None:
        self.calls.append("event")

    def scene(self, path_enu_m, fence, obstacles, landing=None) -> None:
        self.calls.append(f"scene: fence {'about home' if fence is not None else 'none'}")


def test_that_the_recordings_scene_goes_out_once_the_take_off_point_is_known_before_any_row():
    # the take-off is watched in its scene (the path, the fence): it goes out with the batch that learns home,
    # long before the track's first row, and once
    from apf_gcs.core.fence import Fence
    from apf_gcs.flight.machine import apply_fact
    from apf_gcs.flight.ports import HomeAt

    s = Session(RecordingLink(), FlightConfig(fence=Fence(radius_m=10.0)), StillTarget(), status_line=False)
    s.record(rec := SceneRecorder())
    s.execute()
    assert not any(c.startswith("scene") for c in rec.calls)  # home not yet known: nothing to draw it about
    apply_fact(s.flight, HomeAt(1.0, 2.0))
    s.execute()
    s.execute()
    assert [c for c in rec.calls if c.startswith("scene")] == ["scene: fence about home"] and "row" not in rec.calls
    v = s.flight.v  # climbing: a position is a row of the vehicle alone, once, and at most every POSE_EVERY_MS
    for t_ms, up_m in ((5000, 0.4), (5000, 0.4), (5050, 0.45), (5100, 0.5)):
        v.position_enu_m, v.time_boot_ms = (1.0, 2.0, up_m), t_ms
        s.execute()
    assert [r["drone_u_m"] for r in rec.rows] == [0.4, 0.5] and math.isnan(rec.rows[0]["target_e_m"])
