"""``apf-gcs view PATH``: a past flight in Rerun's viewer.

PATH is a flight's log folder (its ``flight.rrd``, or where there is none its CSV, replayed row by row as the
flight logged it), a ``.rrd``, a flight's CSV, or any ``.tlog``: also one that MAVProxy or QGroundControl
recorded of a flight that apf-gcs did not make. Of a tlog it shows what the tlog holds:

* the vehicle (the system of the most LOCAL_POSITION_NED): its position (NED read as ENU), its yaw (ATTITUDE),
  its speed and height; ``world/setpoint``: the velocity setpoints sent to it (SET_POSITION_TARGET_LOCAL_NED),
  as arrows from where it was;
* every other system with a LOCAL_POSITION_NED (a target vehicle, a ship): ``world/system-N``;
* ``events``: STATUSTEXT, and each mode change of the vehicle's HEARTBEAT.

Times: the tlog's own stamps, from its first message. ``--out FILE.rrd`` writes the replay to a file instead
of opening a viewer; ``--serve-s`` keeps a web viewer up that long (default: until Ctrl-C).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import math
import signal
import threading
import time
from collections import Counter
from pathlib import Path

from apf_gcs.core import frames
from apf_gcs.core.errors import ConfigError
from apf_gcs.core.metrics import LOG_COLUMNS

from .recording import INSTALL, Recording, available

TLOG_TYPES = ["LOCAL_POSITION_NED", "ATTITUDE", "SET_POSITION_TARGET_LOCAL_NED", "STATUSTEXT", "HEARTBEAT"]


def parser() -> argparse.ArgumentParser:
    from apf_gcs.core.argtypes import OneLineParser

    p = OneLineParser(prog="apf-gcs view", description="A past flight in Rerun's viewer: a log folder, a .rrd, a "
                      "flight's CSV, or any .tlog (also MAVProxy's or QGroundControl's).")
    p.add_argument("path", type=Path, help="a log folder, FLIGHT.rrd, FLIGHT.csv or FLIGHT.tlog")
    p.add_argument("--view", choices=("web", "native"), default="web", help="the viewer (default: web)")
    p.add_argument("--view-bind", default="127.0.0.1", help="the address the web viewer serves on")
    p.add_argument("--out", type=Path, default=None, help="write the replay to this .rrd instead of viewing it")
    p.add_argument("--serve-s", type=float, default=math.inf, help="keep the web viewer up this long (s)")
    return p


def source(path: Path) -> tuple[str, Path]:
    """What PATH is: ("rrd" | "csv" | "tlog", the file)."""
    if path.is_dir():
        for kind, pattern in (("rrd", "flight.rrd"), ("csv", "*.csv"), ("tlog", "*.tlog")):
            found = sorted(path.glob(pattern))
            if found:
                return kind, found[0]
        raise ConfigError(f"{path}: no flight.rrd, CSV or .tlog in this folder")
    if not path.exists():
        raise ConfigError(f"{path}: no such file or folder")
    suffix = {".rrd": "rrd", ".csv": "csv", ".tlog": "tlog"}.get(path.suffix.lower())
    if suffix is None:
        raise ConfigError(f"{path}: not a .rrd, .csv or .tlog")
    return suffix, path


def replay_csv(rec: Recording, path: Path) -> int:
    from apf_gcs.flight.session import LIVE_COLUMNS

    ch = rec.channel()
    n = 0
    with path.open() as fh:
        reader = csv.reader(fh)
        header = tuple(next(reader, ()))
        if not set(LIVE_COLUMNS) <= set(header):
            raise ConfigError(f"{path}: not a flight's CSV (its header lacks apf-gcs's columns)")
        for row in reader:
            try:
                values = [float(x) for x in row]
            except ValueError:
                continue  # (a torn last line of a killed flight)
            if len(values) == len(header):
                ch.row(header, values)
                n += 1
    return n


def record_offline(out: Path, name: str, log, path_enu_m: list, obstacles: tuple) -> Path:
    """An offline run's log (``core.metrics.LOG_COLUMNS``, one row a control period) as ``flight.rrd`` and
    ``flight.mcap`` in ``out``, stamped with the run's own time, as a flight's recording is; returns the .rrd."""
    rec = Recording(out / "flight.rrd", name=f"simulate-{name}-{out.name}", block=True,
                    mcap_path=out / "flight.mcap")
    ch = rec.channel()
    ch.scene(path_enu_m, None, obstacles)
    columns = (*LOG_COLUMNS, "vehicle_time_ms", "sp_sent")
    for row in log:
        ch.row(columns, [*row, 1000.0 * row[0], 1.0])
    said = rec.close()
    if said["dropped"]:
        raise ConfigError(f"{out / 'flight.rrd'}: {said['dropped']} of the run's rows could not be recorded")
    return out / "flight.rrd"


def replay_tlog(rec: Recording, path: Path) -> Counter:
    """Log what a tlog holds (module docstring); returns the messages used, by type."""
    from apf_gcs.mavlink.dialect import connect

    rr, out = rec.rr, rec.rec
    used: Counter = Counter()
    messages = []
    log = connect(str(path))
    while (m := log.recv_match(type=TLOG_TYPES)) is not None:
        messages.append(m)
    positions = Counter(m.get_srcSystem() for m in messages if m.get_type() == "LOCAL_POSITION_NED")
    if not positions:
        raise ConfigError(f"{path}: no LOCAL_POSITION_NED in this tlog: nothing to show")
    vehicle = positions.most_common(1)[0][0]
    t0 = messages[0]._timestamp
    where: dict[int, tuple[float, float, float]] = {}
    mode = None
    for m in messages:
        kind, sysid = m.get_type(), m.get_srcSystem()
        out.set_time("tlog_time", duration=m._timestamp - t0)
        if kind == "LOCAL_POSITION_NED":
            p = frames.ned_to_enu((m.x, m.y, m.z))
            where[sysid] = p
            name = "world/vehicle" if sysid == vehicle else f"world/system-{sysid}"
            out.log(name, rr.Points3D([p], radii=[0.1]))
            if sysid == vehicle:
                out.log("plots/speed_m_s", rr.Scalars(math.sqrt(m.vx ** 2 + m.vy ** 2 + m.vz ** 2)))
                out.log("plots/height_m", rr.Scalars(p[2]))
        elif kind == "ATTITUDE" and sysid == vehicle:
            out.log("plots/yaw_enu_rad", rr.Scalars(frames.yaw_ned_to_enu(m.yaw)))
        elif kind == "SET_POSITION_TARGET_LOCAL_NED" and m.target_system == vehicle and vehicle in where:
            v = frames.ned_to_enu((m.vx, m.vy, m.vz))
            if all(math.isfinite(c) for c in v):
                out.log("world/setpoint", rr.Arrows3D(origins=[where[vehicle]], vectors=[v]))
        elif kind == "STATUSTEXT":
            out.log("events", rr.TextLog(f"system {sysid}: {m.text}"))
        elif kind == "HEARTBEAT" and sysid == vehicle and m.get_srcComponent() == 1:
            if m.custom_mode != mode:
                mode = m.custom_mode
                out.log("events", rr.TextLog(f"mode {mode}"))
        else:
            continue
        used[kind] += 1
    return used


def cmd_view(argv: list[str]) -> int:
    args = parser().parse_args(argv)
    if not available():
        raise ConfigError(f"apf-gcs view needs Rerun's viewer: {INSTALL}")
    kind, path = source(args.path)
    rec = Recording(args.out, "none" if args.out is not None else args.view, args.view_bind,
                    name=f"replay-{path.stem}", block=True)
    if kind == "rrd":
        with path.open("rb") as fh:
            if not fh.read(4).startswith(b"RRF"):  # (Rerun's FourCC; its importer would only log the error)
                rec.close()
                raise ConfigError(f"{path}: not a Rerun recording")
        rec.rec.log_file_from_path(path)
        what = f"{path}"
    elif kind == "csv":
        what = f"{replay_csv(rec, path)} rows of {path}"
    else:
        used = replay_tlog(rec, path)
        what = f"{sum(used.values())} messages of {path} ({', '.join(f'{n} {k}' for k, n in used.items())})"
    said = rec.close()
    print(f"apf-gcs view: {what}" + (f"; written to {args.out}" if args.out is not None else ""), flush=True)
    serving = args.out is None and args.view == "web"
    end = time.monotonic() + args.serve_s
    with stopped_by_signals() as stop:
        try:
            if rec.url is not None:  # (once all of it is in the viewer's relay: a viewer that connects now sees it)
                print(f"apf-gcs: the view: {rec.url}" + (" (Ctrl-C to stop)" if serving else ""), flush=True)
            while serving and not stop.is_set() and time.monotonic() < end:
                stop.wait(min(0.5, max(0.0, end - time.monotonic())))
        finally:
            rec.release()
    return 0 if said["dropped"] == 0 else 1


@contextlib.contextmanager
def stopped_by_signals():
    """An event set by SIGINT or SIGTERM while inside: the web viewer is served until Ctrl-C (or a service
    manager's stop), also where apf-gcs was started with SIGINT ignored (a non-interactive shell's background
    job), as a flight's are (``flight/session.py``). Their handlers before are put back after."""
    stop = threading.Event()
    signals = (signal.SIGINT, signal.SIGTERM) if threading.current_thread() is threading.main_thread() else ()
    before = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in signals}
    try:
        yield stop
    finally:
        for sig, handler in before.items():
            signal.signal(sig, handler)
