"""The control loop's rows while a flight runs: held in a flat array of doubles, and
streamed to a CSV as they come (so a killed process loses at most a second)."""

from __future__ import annotations

import csv
from array import array
from pathlib import Path

import numpy as np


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
