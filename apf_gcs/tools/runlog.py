"""Writing a run: the control-loop CSV and its figure."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from apf_gcs.core.metrics import COL, LOG_COLUMNS


def write_csv(path: Path, log: np.ndarray, columns: tuple[str, ...] = LOG_COLUMNS) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(columns)
        w.writerows([repr(float(v)) for v in row] for row in log)  # full precision: timestamps need it
    return path


def write_figure(outdir: Path, name: str, log: np.ndarray, tracking_from_s: float, title: str | None = None,
                 fmt: str = "png", obstacles: tuple = ()) -> Path:
    """``<outdir>/<name>.<fmt>`` from a log whose first columns are LOG_COLUMNS (``obstacles``: drawn)."""
    target = log[:, [COL["target_e_m"], COL["target_n_m"], COL["target_u_m"]]]
    drone = log[:, [COL["drone_e_m"], COL["drone_n_m"], COL["drone_u_m"]]]
    from .figures import plot_runs  # (matplotlib: imported only by a run that draws)

    return plot_runs(Path(outdir) / f"{name}.{fmt}", title or f"{name}: target and drone", log[:, COL["t_s"]],
                     target, [drone], [log[:, COL["error_m"]]], ["drone"], tracking_from_s, obstacles)


def write_run(outdir: Path, name: str, log: np.ndarray, tracking_from_s: float, title: str | None = None,
              columns: tuple[str, ...] = LOG_COLUMNS, fmt: str = "png", obstacles: tuple = ()) -> tuple[Path, Path]:
    """``<outdir>/<name>.csv`` and the figure ``<outdir>/<name>.<fmt>``."""
    csv_path = write_csv(Path(outdir) / f"{name}.csv", log, columns)
    return csv_path, write_figure(outdir, name, log, tracking_from_s, title, fmt, obstacles)
