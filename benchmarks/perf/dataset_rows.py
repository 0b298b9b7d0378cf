"""How fast ``apf-gcs dataset`` writes rows: the same scenarios on one local process and on N, in one run,
each repeated; the median rows per second of each, and their ratio.

    python benchmarks/perf/dataset_rows.py [--scenarios 40] [--workers 2] [--repeats 3]

A row is one control period (50 ms) of one scenario's offline closed loop (``tools.scenarios``: random paths
and the paper's shapes, both models, laws and outputs), written to Parquet with the rest of its shard.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from apf_gcs.tools.dataset import main as dataset


def rate(scenarios: int, workers: int, shard_size: int) -> tuple[float, int]:
    out = Path(tempfile.mkdtemp(prefix="apf-dataset-bench-"))
    try:
        t0 = time.perf_counter()
        dataset([str(out), "--scenarios", str(scenarios), "--shard-size", str(shard_size), "--workers",
                 str(workers), "--quiet"])
        wall = time.perf_counter() - t0
        import json

        rows = json.loads((out / "dataset.json").read_text())["rows"]
        return rows / wall, rows
    finally:
        shutil.rmtree(out, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenarios", type=int, default=40)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    shard = max(1, a.scenarios // (2 * a.workers))
    results = {}
    for workers in (1, a.workers):
        runs = [rate(a.scenarios, workers, shard) for _ in range(a.repeats)]
        results[workers] = statistics.median(r for r, _ in runs)
        print(f"{workers} process(es): {runs[0][1]} rows; rows/s per run {[round(r) for r, _ in runs]}, "
              f"median {results[workers]:.0f}")
    print(f"{a.workers} processes / 1: {results[a.workers] / results[1]:.2f}x")


if __name__ == "__main__":
    main()
