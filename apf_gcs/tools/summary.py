"""A flight's summary (``summary.json``, ``--json``), its CSV and its figure."""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

from apf_gcs.core.errors import ObstacleMarginEntered
from apf_gcs.core.metrics import LOG_COLUMNS, metrics, window_warning
from apf_gcs.core.preview import describe
from apf_gcs.flight.session import LIVE_COLUMNS, Session

from .runlog import write_figure
from apf_gcs.core.kinds import Output


def progress_summary(session: Session, name: str) -> dict[str, Any]:
    """What a summary says before the metrics: the end so far ("in flight" until there is one)."""
    f = session.flight
    error = f.outcome.error if f.outcome is not None else None
    return {"mission": name, "end_reason": session.end_reason if f.outcome is not None else "in flight",
            "error": str(error) if error is not None else None,
            "phase": f.phase.value, "autopilot": f.profile.name if f.profile is not None else None,
            "autopilot_version": f.v.version, "output": f.cfg.output, "law": f.cfg.law_name,
            "choice": f.cfg.choice,
            "airframe": f.cfg.airframe_for if f.cfg.output == Output.ATTITUDE else None,
            "final_mode": f.mode_name, "final_armed": f.v.armed,
            "farthest_from_home_m": f.guard.farthest_m if f.home_xy_m is not None else None,
            "landing": f.landing.summary() if f.landing is not None else None,
            "rows": (session.csv.written if session.csv
                                                                          else len(session.rows)),
            "flight_stats": dict(f.stats), "target_stats": dict(session.target.stats),
            "link_stats": dict(session.link.stats), **station_stats(session.link),
            **({"pose_stats": dict(session.pose.feed.stats)} if session.pose is not None else {}),
            "estimate": f.guard.estimate.summary(),
            "schedule": f.schedule.summary(f.profile.setpoint_timeout_s(f.v.params) if f.profile else None),
            **({"limits": {**f.stream.limiter.summary(), "source": f.stream.limits_source}}
               if f.stream.limiter is not None else {}),
            **({"learned": f.stream.net.summary()} if f.stream.net is not None else {}),
            **({"obstacles": {"count": len(f.cfg.obstacles), **f.stream.obstacles.summary()}}
               if f.cfg.obstacles or f.stream.obstacles.setpoints else {})}  # (a formation's: the others)


def write_logs(session: Session, log_dir: Path, name: str, tracking_from_s: float) -> dict:
    """The CSV, the figure and the summary of a flight; returns the summary."""
    log = session.log_array()
    f = session.flight
    summary = progress_summary(session, name)
    if session.csv is not None:
        session.csv.close()
        summary["csv"] = str(session.csv.path)
    if len(log):
        cfg, law = session.cfg, session.cfg.law
        flown = f"{f.profile.name} in {f.profile.tracking_mode}" if f.profile is not None else "the vehicle"
        output = f"{cfg.output} output" + (f" ({f.cfg.airframe_for})" if cfg.output == Output.ATTITUDE else "")
        title = f"{name}: {flown}, {output}, {describe(cfg.law_name, law, cfg.preview)}, speed-up {cfg.speedup:g}"
        png_path = write_figure(log_dir, name, log, tracking_from_s, title, session.figure_format,
                                f.stream.mission_obstacles)
        m = metrics(log[:, : len(LOG_COLUMNS)], tracking_from_s)
        if (warning := window_warning(m, tracking_from_s)) is not None:
            print(f"apf-gcs: warning: {warning}", file=sys.stderr)
            summary["metrics_warning"] = warning
        lat = log[:, LIVE_COLUMNS.index("rx_to_tx_ms")]
        summary.update(m.as_dict())
        summary.update(png=str(png_path), latency_ms_median=float(np.median(lat)),
                       latency_ms_p99=float(np.percentile(lat, 99)))
    # steps: the log's control steps (as offline); setpoints: the tracking setpoints computed, of which
    # setpoints_sent went out (a newer one of the same read replaces the rest: the CSV's sp_sent)
    summary.update(setpoints=f.stats["setpoints"],
                   setpoints_sent=f.stats["setpoints"] - f.stats["setpoints_superseded"],
                   hold_setpoints=f.stats["hold_setpoints"])
    if session.link.tlog:
        summary["tlog"] = str(session.link.tlog.path)
    return summary


def margin_entered(obstacles: Any) -> ObstacleMarginEntered | None:
    """A flight's or a run's obstacle record (a summary's ``obstacles``) as the error it is, if the vehicle
    was ever inside a margin."""
    if not isinstance(obstacles, dict):
        return None
    nearest = obstacles.get("min_clearance_m")
    if not obstacles.get("inside_margin_s") and not (isinstance(nearest, (int, float)) and nearest < 0):
        return None
    inside_s, deepest_m = obstacles["inside_margin_s"], -obstacles["min_clearance_m"]
    return ObstacleMarginEntered(f"the vehicle was inside an obstacle's margin for {inside_s:.2f} s "
                                 f"(at most {deepest_m:.2f} m in)")


def station_stats(link) -> dict:
    """The ``--out`` stations' counters, when there are stations."""
    stations = getattr(link, "stations", None)
    return {"station_stats": {"urls": stations.urls, **stations.stats}} if stations is not None else {}


def write_json(path: Path, doc: dict) -> None:
    """Write a JSON file whole or not at all (a kill mid-write leaves the previous one)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(json_safe(doc), indent=1, allow_nan=False) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def json_safe(value):
    """The value with every non-finite float as null: JSON has no NaN or infinity."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value
