"""``apf-gcs dataset OUT --from-logs DIR``: flown log folders (SITL or hardware) as the data set's rows.

A log folder is what a flight leaves: its CSV (the law's rows, each with the vehicle time of the estimate it
was computed on), ``flight.tlog`` and ``summary.json``. The rows are the CSV's; the vehicle's tilt is the
tlog's ATTITUDE (MAVLink's roll and pitch of body FRD in NED), interpolated at each row's vehicle time and
turned to FLU's signs. The keys: ``scenario`` the folder's index (the card lists the folders), ``shape`` the
mission's name, ``model`` the autopilot (ArduPilot, PX4), ``law`` and ``output`` the flight's.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from apf_gcs.core import frames
from apf_gcs.core.errors import ConfigError
from apf_gcs.core.metrics import LOG_COLUMNS


def log_folders(root: Path) -> list[Path]:
    """The folders under ``root`` (itself included) that hold a flight's summary.json and flight.tlog."""
    if not root.is_dir():
        raise ConfigError(f"--from-logs {root}: not a folder")
    found = sorted({p.parent for p in root.rglob("summary.json") if (p.parent / "flight.tlog").is_file()})
    if not found:
        raise ConfigError(f"--from-logs {root}: no log folder (summary.json and flight.tlog) under it")
    return found


def _csv_rows(folder: Path, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(rows of LOG_COLUMNS, their vehicle_time_ms) of the folder's flight CSV."""
    path = folder / f"{name}.csv"
    if not path.is_file():
        candidates = [p for p in folder.glob("*.csv")]
        if len(candidates) != 1:
            raise ConfigError(f"{folder}: no flight CSV ({name}.csv)")
        path = candidates[0]
    with path.open(newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader, [])
        want = [*LOG_COLUMNS, "vehicle_time_ms"]
        if not set(want) <= set(header):
            raise ConfigError(f"{path}: not a flight's CSV (its header lacks apf-gcs's columns)")
        idx = [header.index(c) for c in want]
        rows = []
        for row in reader:
            try:
                values = [float(row[i]) for i in idx]
            except (ValueError, IndexError):
                continue  # a torn last line (a killed flight)
            rows.append(values)
    a = np.asarray(rows, dtype=float).reshape(-1, len(want))
    return a[:, :-1], a[:, -1]


def _tilts(folder: Path, sysid: int | None, t_ms: np.ndarray) -> np.ndarray:
    """(rows, 2) (roll_left, pitch_forward) rad at the rows' vehicle times, from the tlog's ATTITUDE (NaN where
    it has none)."""
    from apf_gcs.mavlink.dialect import connect

    log = connect(str(folder / "flight.tlog"))
    att = []
    while (m := log.recv_match(type="ATTITUDE")) is not None:
        if sysid is None or m.get_srcSystem() == sysid:
            att.append((m.time_boot_ms, *frames.tilt_mavlink_to_flu(m.roll, m.pitch)))
    if not att:
        return np.full((len(t_ms), 2), np.nan)
    a = np.asarray(sorted(att))
    return np.stack([np.interp(t_ms, a[:, 0], a[:, 1], left=np.nan, right=np.nan),
                     np.interp(t_ms, a[:, 0], a[:, 2], left=np.nan, right=np.nan)], axis=1)


def logs_shards(root: Path, out: Path) -> list[dict]:
    """One shard per log folder under ``root``, in ``out/data``; their card entries."""
    import pyarrow.parquet as pq

    from .dataset_schema import columns_of, table_of

    shards = []
    for i, folder in enumerate(log_folders(root)):
        try:
            summary = json.loads((folder / "summary.json").read_text())
        except (OSError, ValueError) as exc:
            raise ConfigError(f"{folder / 'summary.json'}: {exc}") from None
        log, t_ms = _csv_rows(folder, str(summary.get("mission", "")))
        if len(log) < 2:
            continue
        dt_s = float(np.median(np.diff(log[:, 0])))
        cols = columns_of(log, _tilts(folder, (summary.get("config") or {}).get("vehicle_sysid"), t_ms), dt_s)
        keys = {"scenario": i, "shape": str(summary.get("mission", "")), "model": str(summary.get("autopilot", "")),
                "law": str(summary.get("law", "")), "output": str(summary.get("output", ""))}
        table = table_of([(keys, cols)])
        table = table.replace_schema_metadata({"apf_gcs": json.dumps({"log": str(folder)})})
        path = out / "data" / f"log-{i:05d}.parquet"
        pq.write_table(table, path, compression="zstd")
        shards.append({"file": f"data/{path.name}", "log": str(folder), "rows": table.num_rows})
    return shards
