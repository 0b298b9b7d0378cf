"""A flight as it flies, in Rerun's viewer: ``flight.rrd`` in every log folder, and ``--view web|native`` live.

**Off the control path.** The session hands each CSV row and each line it says to a ``Channel``, which only
puts them on a bounded queue; one worker thread logs them to Rerun (``rerun-sdk``, the ``view`` extra), each
entity's rows as columns once a batch (``Recording.batch_s``). A full queue drops the frame and counts it
(``dropped``), never a setpoint.

**What it shows** (ENU metres in the flight's world frame, on the ``vehicle_time`` timeline; a formation's
vehicles each under their own ``world/vehicle-N``):

* ``world/vehicle``: where it is, in its measured attitude (a box the size of a small quadrotor); ``world/trail``:
  the last TRAIL_S seconds of it (a point every TRAIL_STEP_S, logged every TRAIL_EVERY_S);
  ``world/velocity``: the field's command V_C from the vehicle;
* ``world/target``: the target (or the formation slot) now; ``world/path``: the mission's path, static;
* ``world/fence``: the fence about home; ``world/obstacles``: each obstacle as its margin (a sphere or a
  pole of radius + margin; a wall's outline);
* ``world/pad``: on ``--end land-on-target``, the pad and the landing gate's cone, under the target;
* ``plots/error_m``, ``plots/speed_m_s``, ``plots/height_m``; ``status/setpoints_hz``, ``status/battery_pct``;
* ``events``: every line the flight says, each phase and autopilot mode, and the end reason.

``--view web`` serves the recording from this machine (a Rerun relay and the bundled web viewer, no internet:
the URL is printed); ``--view native`` starts Rerun's own viewer. Without the extra, ``--view`` is a one-line
error, and the log folder has no ``flight.rrd`` (the summary says so).
"""

from __future__ import annotations

import atexit
import contextlib
import math
import os
import queue
import subprocess
import sys
import threading
from collections import defaultdict, deque
from pathlib import Path

from apf_gcs.core import frames

from .rerun_server import RELAY_MEMORY, stop_server, finish_rrd, free_tcp_port, serve_web

INSTALL = "pip install 'apf-gcs[view]'"
LIVE_FLUSH_S, FILE_FLUSH_S = 0.2, 1.0  # seconds between the recording's batches (see Recording)
BLOCK_S = 5.0  # the longest a waiting recording waits for room on its queue (then the frame is dropped, counted)
RELEASE_S = 5.0  # the longest --view web's end waits for what was sent to reach its relay
QUEUE_FRAMES = 500  # rows and lines waiting for the worker (25 s of a 20 Hz flight); beyond, a frame is dropped
TRAIL_S = 20.0  # vehicle seconds of trail
TRAIL_STEP_S = 0.25  # between its points
TRAIL_EVERY_S = 0.5  # between the strips logged
RATE_WINDOW_S = 1.0  # the setpoint rate is counted over this much vehicle time
BODY_HALF_M = (0.25, 0.25, 0.06)  # a small quadrotor's box
SCALARS = ("error_m", "speed_m_s", "height_m", "setpoints_hz", "battery_pct")
STATUS = ("setpoints_hz", "battery_pct")  # the link's and the vehicle's state: a plot of their own, beside the tracking
GATE_RINGS = 6  # the landing gate's cone, drawn as this many rings (and the pad's) up to the approach height
SHOWN_HEIGHT_M = 10.0  # an obstacle or fence without a top is drawn this high
EYE_ENU_M, LOOK_AT_ENU_M = (-7.0, -9.0, 6.0), (1.0, 0.0, 0.5)  # where the 3-D view opens: the flight, not the fence


# Rerun's warning that a file without a footer is slow to seek: ours gets its footer once the flight has ended
# (finish_rrd), and the warning would break our one-line errors
QUIET_FOOTER = "re_log_encoding::rrd::file_sink=error"


def _rerun():
    """The SDK, imported with that one warning muted: its Rust log reads RUST_LOG once, at import."""
    if "rerun" not in sys.modules:
        os.environ["RUST_LOG"] = f"{os.environ.get('RUST_LOG') or 'warn'},{QUIET_FOOTER}"
    import rerun

    return rerun


def available() -> bool:
    try:
        _rerun()
    except ImportError:
        return False
    return True


def foxglove_available() -> bool:
    try:
        import foxglove  # noqa: F401
    except ImportError:
        return False
    return True


class McapLog:
    """The same flight in Foxglove's schemas (``foxglove-sdk``), in ``flight.mcap``: each vehicle's pose
    (PoseInFrame, frame ``world``), its target (Point3InFrame), its scalars (one JSON message a row) and its lines
    (Log), stamped in vehicle time."""

    def __init__(self, path: Path) -> None:
        import foxglove
        from foxglove import channels

        self.fg, self.channels = foxglove, channels
        self.ctx = foxglove.Context()
        self.writer = foxglove.open_mcap(str(path), allow_overwrite=True, context=self.ctx)
        self._open: dict[str, object] = {}

    def _channel(self, topic: str, kind: str):
        if topic not in self._open:
            if kind == "scalars":
                schema = {"type": "object", "properties": {n: {"type": "number"} for n in SCALARS}}
                self._open[topic] = self.fg.Channel(topic, schema=schema, context=self.ctx)
            else:
                self._open[topic] = getattr(self.channels, f"{kind}Channel")(topic, context=self.ctx)
        return self._open[topic]

    def row(self, prefix: str, t_s: float, p, yaw: float, target, scalars: dict) -> None:
        from foxglove import messages as m

        ns = int(t_s * 1e9)
        stamp = m.Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)
        qw, qx, qy, qz = frames.euler_to_quaternion(0.0, 0.0, yaw if math.isfinite(yaw) else 0.0)  # about up
        pose = m.Pose(position=m.Vector3(x=p[0], y=p[1], z=p[2]), orientation=m.Quaternion(x=qx, y=qy, z=qz, w=qw))
        self._channel(f"/{prefix}/pose", "PoseInFrame").log(m.PoseInFrame(timestamp=stamp, frame_id="world",
                                                                        pose=pose), log_time=ns)
        if target is not None:
            self._channel(f"/{prefix}/target", "Point3InFrame").log(m.Point3InFrame(
                timestamp=stamp, frame_id="world", point=m.Point3(x=target[0], y=target[1], z=target[2])),
                log_time=ns)
        self._channel(f"/{prefix}/scalars", "scalars").log({k: v for k, v in scalars.items() if math.isfinite(v)},
                                                          log_time=ns)

    def event(self, prefix: str, t_s: float, text: str, warning: bool) -> None:
        from foxglove import messages as m

        ns = int(t_s * 1e9)
        self._channel(f"/{prefix}/events", "Log").log(m.Log(
            timestamp=m.Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000),
            level=m.LogLevel.Warning if warning else m.LogLevel.Info, message=text, name="apf-gcs", file="",
            line=0), log_time=ns)

    def close(self) -> None:
        self.writer.close()


class Recording:
    """One Rerun recording (a flight's, or a formation's), its sinks and its worker."""

    def __init__(self, rrd_path: Path | None, view: str = "none", bind: str = "127.0.0.1",
                 grpc_port: int | None = None, web_port: int | None = None, name: str = "apf-gcs",
                 block: bool = False, mcap_path: Path | None = None) -> None:
        rr = _rerun()
        self.rr = rr
        # the batcher's tick: each tick's rows of an entity are one chunk, and at a flight's 50 Hz the default
        # (8 ms: a chunk a row) grew apf-gcs's memory by chunks it never gave back; a live viewer gets them
        # every LIVE_FLUSH_S, a file every FILE_FLUSH_S
        tick = LIVE_FLUSH_S if view in ("web", "native") else FILE_FLUSH_S
        self.batch_s = tick  # each channel's rows go out as one chunk per entity this often (vehicle time)
        self.channels: list[Channel] = []
        self.rec = rr.RecordingStream("apf-gcs", recording_id=name,
                                      batcher_config=rr.ChunkBatcherConfig(flush_tick=tick))
        self.url: str | None = None
        self.rrd_path = rrd_path
        self.server: subprocess.Popen | None = None  # --view web's relay and viewer
        # no footer while it flies: its manifest of every chunk is kept in memory until the end (a flight's memory
        # grew by 8.8 MB per 10 minutes with one, and was flat without). close() compacts it and adds one
        sinks: list = [rr.FileSink(str(rrd_path), write_footer=False)] if rrd_path is not None else []
        if view == "web":  # the relay and the web viewer in their own process: their memory and CPU are not ours
            port, web = grpc_port or free_tcp_port(), web_port or free_tcp_port()
            uri = f"rerun+http://{bind}:{port}/relay"
            self.server = serve_web(bind, port, web)
            sinks.append(rr.GrpcSink(url=uri))
            self.url = f"http://{bind}:{web}/?url={uri}"
        elif view == "native":
            port = grpc_port or free_tcp_port()
            sinks.append(rr.RelayServerSink(bind, port, server_memory_limit=RELAY_MEMORY))
            rr.spawn(connect=False, recording=self.rec)
            self.url = f"rerun+http://{bind}:{port}/relay"
        self.rec.set_sinks(*sinks, default_blueprint=self.blueprint())
        if self.server is not None:  # (after Rerun's own exit handler is registered: so this one runs before it)
            atexit.register(self.release)
        self.mcap = McapLog(mcap_path) if mcap_path is not None and foxglove_available() else None
        self.queue: queue.Queue = queue.Queue(maxsize=QUEUE_FRAMES)
        # a replay, and a flight in lockstep (its simulator waits for it: nothing is late for the wait), wait for
        # the worker, at most BLOCK_S; a flight that a real vehicle paces never does
        self.block = block
        self.dropped = self.logged = 0
        self._worker = threading.Thread(target=self._work, name="rerun-recording", daemon=True)
        self._worker.start()

    def blueprint(self):
        import rerun.blueprint as rrb

        eye = rrb.EyeControls3D(position=EYE_ENU_M, look_target=LOOK_AT_ENU_M)  # the take-off's neighbourhood
        scene = rrb.Spatial3DView(origin="/world", name="the flight", eye_controls=eye)
        side = rrb.Vertical(rrb.TimeSeriesView(origin="/plots", name="error, speed, height"),
                            rrb.TimeSeriesView(origin="/status", name="setpoints, battery"),
                            rrb.TextLogView(origin="/events", name="events"), row_shares=[2, 1, 2])
        return rrb.Blueprint(rrb.Horizontal(scene, side, column_shares=[3, 2]), collapse_panels=True)

    def release(self) -> None:
        """End --view web's viewer: what was sent goes into its relay (at most RELEASE_S), the sinks are let go,
        then its server is stopped. At exit, before Rerun's own handler, which would flush into a stopped relay."""
        if self.server is None or self.server.poll() is not None:
            return
        with contextlib.suppress(Exception):
            self.rec.flush(timeout_sec=RELEASE_S)
        with contextlib.suppress(Exception):
            self.rec.disconnect()
        stop_server(self.server)

    def channel(self, prefix: str = "", origin=lambda: (0.0, 0.0, 0.0)) -> Channel:
        """A vehicle's part; ``origin()``: where its local frame's origin is in the world's (a formation's
        vehicles each fly in their own), read as each row is logged."""
        channel = Channel(self, prefix, origin)
        self.channels.append(channel)
        return channel

    def put(self, item: tuple) -> None:
        try:
            self.queue.put(item, block=self.block, timeout=BLOCK_S if self.block else None)
        except queue.Full:
            self.dropped += 1

    def _work(self) -> None:
        while True:
            item = self.queue.get()
            if item is None:
                for channel in self.channels:  # what each has batched
                    with contextlib.suppress(Exception):
                        channel.flush()
                return
            channel, kind, payload = item
            try:
                getattr(channel, f"_log_{kind}")(payload)
                self.logged += 1
            except Exception:  # noqa: BLE001 (a viewer's failure is never the flight's)
                self.dropped += 1

    def close(self) -> dict:
        """Log what is queued, flush the file, and say what was logged and dropped."""
        with contextlib.suppress(queue.Full):
            self.queue.put(None, timeout=5.0)
        self._worker.join(10.0)
        with contextlib.suppress(Exception):
            self.rec.flush(timeout_sec=5.0)
        if self.mcap is not None:
            with contextlib.suppress(Exception):
                self.mcap.close()
        if not self.url:  # (a viewer's relay lives as long as the recording: keep it for the process's life)
            with contextlib.suppress(Exception):
                self.rec.disconnect()  # flight.rrd is complete
        footer = self.rrd_path is not None and self.rrd_path.exists() and finish_rrd(self.rrd_path)
        return {"logged": self.logged, "dropped": self.dropped, "url": self.url, "rrd_footer": footer}


class Channel:
    """One vehicle's part of a recording: what the session calls (``row``, ``event``, ``scene``), queued."""

    def __init__(self, recording: Recording, prefix: str, origin=lambda: (0.0, 0.0, 0.0)) -> None:
        self.recording, self.rr, self.rec, self.origin = recording, recording.rr, recording.rec, origin
        self.name = prefix or "vehicle"  # its MCAP topics' prefix
        self.world = f"world/{prefix}" if prefix else "world"
        self.plots = f"plots/{prefix}" if prefix else "plots"
        self.status = f"status/{prefix}" if prefix else "status"
        self.events = f"events/{prefix}" if prefix else "events"
        self.columns: dict[str, int] = {}
        self.trail: deque[tuple[float, tuple[float, float, float]]] = deque()
        self.sent: deque[float] = deque()  # vehicle times of the setpoints sent within RATE_WINDOW_S
        self.t_s = 0.0
        self.landing = False  # the scene has a pad (a flight that ends on the target)
        self._body_logged = False
        self._next_trail_s = -math.inf
        self._batch: defaultdict[str, list] = defaultdict(list)  # the rows not yet sent, column by column

    # what the session calls (its thread): queue only
    def row(self, columns: tuple[str, ...], values: list) -> None:
        self.recording.put((self, "row", (columns, values)))

    def event(self, text: str, t_s: float | None = None) -> None:
        """A line of the flight at vehicle time ``t_s`` (None: the newest row's)."""
        self.recording.put((self, "event", (text, t_s)))

    def scene(self, path_enu_m: list, fence, obstacles: tuple, landing=None) -> None:
        """The static scene: the mission's path, the fence, the obstacles, and with ``landing`` (a flight that
        ends on the target: its ``LandingParams``) the pad and its gate, which then move with the target."""
        self.recording.put((self, "scene", (path_enu_m, fence, obstacles, landing)))

    # the worker's
    def _log_row(self, payload) -> None:
        """A row into the batch (sent as columns, one chunk per entity, every ``batch_s`` of vehicle time: a chunk
        a row costs the SDK memory it never gives back, and a log call per entity per row a core's 5 %)."""
        columns, values = payload
        if not self.columns:
            self.columns = {name: k for k, name in enumerate(columns)}
        c = self.columns

        def v(name: str) -> float:
            return float(values[c[name]])

        t = v("vehicle_time_ms") / 1000.0
        self.t_s = t
        o = self.origin() or (0.0, 0.0, 0.0)
        p = (v("drone_e_m") + o[0], v("drone_n_m") + o[1], v("drone_u_m") + o[2])
        yaw = v("drone_yaw_enu_rad")
        tilt = (v("roll_frd_rad"), v("pitch_frd_rad")) if "roll_frd_rad" in c else (math.nan, math.nan)
        if all(math.isfinite(x) for x in (*tilt, yaw)):  # the measured attitude (a live flight's)
            w, x, y, z = frames.attitude_ned_frd_to_enu_flu(*tilt, frames.yaw_enu_to_ned(yaw))
        else:  # the heading alone (a CSV's row): about up
            w, x, y, z = frames.euler_to_quaternion(0.0, 0.0, yaw if math.isfinite(yaw) else 0.0)
        b = self._batch
        b["t"].append(t)
        b["p"].append(p)
        b["q"].append((x, y, z, w))
        if not self.trail or t - self.trail[-1][0] >= TRAIL_STEP_S:
            self.trail.append((t, p))
        while self.trail and self.trail[0][0] < t - TRAIL_S:
            self.trail.popleft()
        if t >= self._next_trail_s:  # (the whole strip, twice a second: a recording's size stays a row's)
            self._next_trail_s = t + TRAIL_EVERY_S
            b["trail_t"].append(t)
            b["trail"].append([q for _, q in self.trail] + [p])
        aim = (v("target_e_m") + o[0], v("target_n_m") + o[1], v("target_u_m") + o[2])
        target = aim if all(math.isfinite(x) for x in aim) else None  # (a row of the vehicle alone: none)
        if target is not None:
            b["target_t"].append(t)
            b["target"].append(target)
            b["pad"].append((target[0], target[1], o[2]))  # the pad (and its gate) under the target, on the ground
        vc = (v("vc_e_m_s"), v("vc_n_m_s"), v("vc_u_m_s"))
        if all(math.isfinite(x) for x in vc):
            b["vc_t"].append(t)
            b["vc"].append((p, vc))
        speed = math.sqrt(v("drone_ve_m_s") ** 2 + v("drone_vn_m_s") ** 2 + v("drone_vu_m_s") ** 2)
        if v("sp_sent") > 0:
            self.sent.append(t)
        while self.sent and self.sent[0] < t - RATE_WINDOW_S:
            self.sent.popleft()
        scalars = {"error_m": v("error_m"), "speed_m_s": speed, "height_m": p[2],
                   "setpoints_hz": len(self.sent) / RATE_WINDOW_S}
        if "battery_pct" in c and v("battery_pct") >= 0.0:
            scalars["battery_pct"] = v("battery_pct")
        for name, value in scalars.items():
            if math.isfinite(value):
                b[f"{name}_t"].append(t)
                b[name].append(value)
        if (mcap := self.recording.mcap) is not None:
            mcap.row(self.name, t, p, yaw, target, scalars)
        if t - b["t"][0] >= self.recording.batch_s:
            self.flush()

    def flush(self) -> None:
        """The batched rows, as columns on the ``vehicle_time`` timeline."""
        b, rr, rec, w = self._batch, self.rr, self.rec, self.world
        if not b["t"]:
            return
        self._batch = defaultdict(list)

        def at(times: list) -> list:
            return [rr.TimeColumn("vehicle_time", duration=times)]

        if not self._body_logged:  # (the box moves with its parent's transform: logged once, static)
            self._body_logged = True
            rec.log(f"{w}/vehicle/body", rr.Boxes3D(half_sizes=[BODY_HALF_M], colors=[(60, 140, 255)]), static=True)
        rec.send_columns(f"{w}/vehicle", at(b["t"]), rr.Transform3D.columns(translation=b["p"], quaternion=b["q"]))
        if b["target"]:
            k = len(b["target"])
            rec.send_columns(f"{w}/target", at(b["target_t"]), rr.Points3D.columns(
                positions=b["target"], radii=[0.08] * k, colors=[(255, 80, 60)] * k))
            if self.landing:
                rec.send_columns(f"{w}/pad", at(b["target_t"]), rr.Transform3D.columns(translation=b["pad"]))
        if b["trail"]:
            rec.send_columns(f"{w}/trail", at(b["trail_t"]), rr.LineStrips3D.columns(
                strips=b["trail"], colors=[(60, 140, 255)] * len(b["trail"])))
        if b["vc"]:
            k = len(b["vc"])
            rec.send_columns(f"{w}/velocity", at(b["vc_t"]), rr.Arrows3D.columns(
                origins=[o for o, _ in b["vc"]], vectors=[d for _, d in b["vc"]], colors=[(80, 220, 120)] * k))
        for name in SCALARS:
            if b[name]:
                rec.send_columns(f"{self.status if name in STATUS else self.plots}/{name}", at(b[f"{name}_t"]),
                                 rr.Scalars.columns(scalars=b[name]))

    def _log_event(self, payload) -> None:
        text, t_s = payload
        t_s = self.t_s if t_s is None else t_s
        self.rec.set_time("vehicle_time", duration=t_s)
        warning = text.startswith(("warning", "error")) or "warning:" in text
        self.rec.log(self.events, self.rr.TextLog(text, level="WARN" if warning else "INFO"))
        if (mcap := self.recording.mcap) is not None:
            mcap.event(self.name, t_s, text, warning)

    def _log_scene(self, payload) -> None:
        rr, rec = self.rr, self.rec
        path, fence, obstacles, landing = payload
        if landing is not None:
            self.landing = True
            rec.log(f"{self.world}/pad/deck", rr.LineStrips3D([ring_m(landing.pad_radius_m, 0.0)],
                                                              colors=[(255, 170, 60)], radii=[0.02]), static=True)
            heights = [landing.approach_m * k / GATE_RINGS for k in range(GATE_RINGS + 1)]
            rec.log(f"{self.world}/pad/gate", rr.LineStrips3D([ring_m(landing.cone_m(h), h) for h in heights],
                                                              colors=[(120, 200, 120, 160)]), static=True)
        if path:
            rec.log(f"{self.world}/path", rr.LineStrips3D([path], colors=[(255, 170, 60)], radii=[0.01]), static=True)
        if fence is not None:
            rec.log(f"{self.world}/fence", rr.LineStrips3D(fence_outline(fence), colors=[(200, 60, 60)]), static=True)
        grey = [(160, 160, 160, 120)]
        for k, ob in enumerate(obstacles):
            entity = f"{self.world}/obstacles/{k}"
            if hasattr(ob, "center_m"):  # a sphere: its margin's
                r = ob.radius_m + ob.margin_m
                rec.log(entity, rr.Ellipsoids3D(centers=[tuple(ob.center_m)], half_sizes=[(r, r, r)], colors=grey),
                        static=True)
                continue
            floor = max(ob.floor_m, 0.0)
            ceiling = min(ob.ceiling_m, floor + SHOWN_HEIGHT_M)
            fp = ob.footprint
            if hasattr(fp, "radius_m"):  # a pole: a cylinder of its radius and margin
                rec.log(entity, rr.Cylinders3D(lengths=[ceiling - floor], radii=[fp.radius_m + ob.margin_m],
                                               centers=[(fp.center_e_m, fp.center_n_m, (floor + ceiling) / 2)],
                                               colors=grey), static=True)
            else:  # a wall or a block: its outline, at its floor and its top
                ring = [*fp.vertices_m, fp.vertices_m[0]]
                rec.log(entity, rr.LineStrips3D([[(x, y, z) for x, y in ring] for z in (floor, ceiling)],
                                                colors=grey), static=True)


def ring_m(radius_m: float, up_m: float, n: int = 48) -> list:
    """A horizontal circle about the origin, as a line strip."""
    return [(radius_m * math.cos(2 * math.pi * k / n), radius_m * math.sin(2 * math.pi * k / n), up_m)
            for k in range(n + 1)]


def fence_outline(fence) -> list:
    """The fence's floor and ceiling outlines (a circle of its radius about its centre), as line strips."""
    ring = [(fence.center_e_m + x, fence.center_n_m + y) for x, y, _ in ring_m(fence.radius_m, 0.0, 64)]
    return [[(x, y, z) for x, y in ring] for z in (fence.alt_min_m, min(fence.alt_max_m, SHOWN_HEIGHT_M))]