"""Writing a run: the control-loop CSV and its figure."""

from __future__ import annotations

import csv
from array import array
from pathlib import Path

import numpy as np

from .figures import plot_runs
from .metrics import COL, LOG_COLUMNS


def write_csv(path: Path, log: np.ndarray, columns: tuple[str, ...] = LOG_COLUMNS) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(columns)
        w.writerows([repr(float(v)) for v in row] for row in log)  # full precision: timestamps need it
    return path


class RowLog:
    """Control-loop rows in one flat array of doubles (8 bytes a value, not a
    Python float object each), for flights of hours."""

    def __init__(self, columns: tuple[str, ...]) -> None:
        self.columns = columns
        self._data = array("d")

    def append(self, row: list[float]) -> None:
        if len(row) != len(self.columns):
            raise ValueError(f"a row has {len(self.columns)} values, got {len(row)}")
        self._data.extend(row)

    def __len__(self) -> int:
        return len(self._data) // len(self.columns)

    def value(self, row: int, column: str) -> float:
        return self._data[row * len(self.columns) + self.columns.index(column)] if row >= 0 else \
            self._data[(len(self) + row) * len(self.columns) + self.columns.index(column)]

    def array(self, start: int = 0) -> np.ndarray:
        """Rows start.. as an (n, columns) array (a copy)."""
        n = len(self.columns)
        return np.frombuffer(self._data, dtype=float)[start * n:].reshape(-1, n).copy()

    def clear(self) -> None:
        del self._data[:]


class CsvStream:
    """A CSV written as it grows: the header at once, then rows appended and
    flushed by the session (every second of vehicle time and half second of
    wall time), so a killed process loses at most that. The rows written are
    dropped from memory: a flight of hours keeps a flat footprint, and its
    metrics and figure are made from the file at the end (:meth:`read`)."""

    def __init__(self, path: Path, columns: tuple[str, ...]) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._f = path.open("w", newline="", encoding="utf-8")
        self._w = csv.writer(self._f)
        self._w.writerow(columns)
        self.written = 0

    def append(self, rows: RowLog) -> None:
        """Write the rows held, flush, and let them go."""
        new = rows.array()
        self._w.writerows([repr(v) for v in row] for row in new.tolist())
        self.written += len(new)
        rows.clear()
        self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self._f.close()

    def read(self, n_columns: int) -> np.ndarray:
        """Every row written, back from the file, as an (n, columns) array."""
        self._f.flush()
        if self.written == 0:
            return np.empty((0, n_columns))
        return np.loadtxt(self.path, delimiter=",", skiprows=1, ndmin=2)


def write_figure(outdir: Path, name: str, log: np.ndarray, tracking_from_s: float, title: str | None = None,
                 fmt: str = "png") -> Path:
    """``<outdir>/<name>.<fmt>`` from a log whose first columns are LOG_COLUMNS."""
    target = log[:, [COL["target_e_m"], COL["target_n_m"], COL["target_u_m"]]]
    drone = log[:, [COL["drone_e_m"], COL["drone_n_m"], COL["drone_u_m"]]]
    return plot_runs(Path(outdir) / f"{name}.{fmt}", title or f"{name}: target and drone", log[:, COL["t_s"]],
                     target, [drone], [log[:, COL["error_m"]]], ["drone"], tracking_from_s)


def write_run(outdir: Path, name: str, log: np.ndarray, tracking_from_s: float, title: str | None = None,
              columns: tuple[str, ...] = LOG_COLUMNS, fmt: str = "png") -> tuple[Path, Path]:
    """``<outdir>/<name>.csv`` and the figure ``<outdir>/<name>.<fmt>``."""
    csv_path = write_csv(Path(outdir) / f"{name}.csv", log, columns)
    return csv_path, write_figure(outdir, name, log, tracking_from_s, title, fmt)
