"""The demo mission through the full MAVLink path in lockstep: how long it takes, and that it is the same
flight every time (issue 28's bar).

    python benchmarks/perf/lockstep.py [--repeats 3] [--mission rectangle] [--busy 2] [--cap 20] [--json DIR]

Each repeat runs the README's first command at ``--speedup max`` (apf-gcs starts apf-sim in lockstep: 200 s
of tracking plus its boot, about 250 s of vehicle time) and reports the wall seconds of the whole command
(start-up, flight, logs and figure) and of the flight alone (from the CSV's first row to its last, by the
file's own clock: its creation and last write). Then the same with ``--busy`` loops of ``while 1: pass`` on
the cores. Every run's summary figures and CSV are compared with the first: the same command, one result.
Medians, and the ratio of loaded to quiet measured in the same run. ``--cap N`` flies it once more, quiet, at
``--speedup N`` (a cap in lockstep: the README's own command at 20). ``--json DIR`` writes DIR/lockstep.json,
which docs/performance.md's table is written from (``python -m apf_gcs.testing.tables --write``).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from apf_gcs.testing.tables import save

FIGURES = ("rms_error_m", "p95_error_m", "max_error_m", "mean_error_m", "setpoints", "setpoints_sent",
           "hold_setpoints", "exit_code", "end_reason")


def one(mission: str, speedup: str = "max") -> tuple[float, dict, str]:
    with tempfile.TemporaryDirectory(prefix="bench-lockstep-") as d:
        t0 = time.monotonic()
        r = subprocess.run([sys.executable, "-m", "apf_gcs", "--mission", mission, "--speedup", speedup,
                            "--log-dir", d, "--quiet", "--json"], capture_output=True, text=True, timeout=600)
        wall = time.monotonic() - t0
        if r.returncode != 0:
            raise SystemExit(f"the flight failed (exit {r.returncode}): {r.stderr.strip()[-300:]}")
        summary = json.loads(r.stdout.strip().splitlines()[-1])
        digest = hashlib.sha256(Path(summary["csv"]).read_bytes()).hexdigest()[:16]
    return wall, {k: summary.get(k) for k in FIGURES}, digest


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--mission", default="rectangle")
    ap.add_argument("--busy", type=int, default=2, help="busy loops beside the loaded runs")
    ap.add_argument("--cap", type=int, default=20, help="the --speedup of one more quiet run (0: none)")
    ap.add_argument("--json", type=Path, help="write DIR/lockstep.json")
    a = ap.parse_args()
    runs: dict[str, list[tuple[float, dict, str]]] = {"quiet": [], "loaded": []}
    for kind in runs:
        busy = [subprocess.Popen([sys.executable, "-c", "while 1: pass"]) for _ in range(a.busy if kind == "loaded"
                                                                                           else 0)]
        try:
            for _ in range(a.repeats):
                runs[kind].append(one(a.mission))
        finally:
            for p in busy:
                p.kill()
    capped = [one(a.mission, str(a.cap))] if a.cap > 0 else []
    first = runs["quiet"][0]
    same = all(r[1] == first[1] and r[2] == first[2] for rs in (*runs.values(), capped) for r in rs)
    print(f"| {a.mission}, --speedup max, lockstep | median wall s | runs | the same summary and CSV as the first |")
    print("|---|---:|---|---|")
    for kind, rs in runs.items():
        walls = [r[0] for r in rs]
        print(f"| {kind}{f' ({a.busy} busy loops)' if kind == 'loaded' else ''} | {statistics.median(walls):.2f} | "
              f"{', '.join(f'{w:.2f}' for w in walls)} | {all(r[1] == first[1] and r[2] == first[2] for r in rs)} |")
    ratio = statistics.median(r[0] for r in runs["loaded"]) / statistics.median(r[0] for r in runs["quiet"])
    if capped:
        print(f"| quiet, --speedup {a.cap} | {capped[0][0]:.2f} | {capped[0][0]:.2f} | "
              f"{capped[0][1] == first[1] and capped[0][2] == first[2]} |")
    print(f"\nloaded / quiet: {ratio:.2f}; RMS {first[1]['rms_error_m']:.4f} m, CSV sha256 {first[2]}; "
          f"{'one result' if same else 'RESULTS DIFFER'}")
    if a.json is not None:
        save("lockstep", {"mission": a.mission, "repeats": a.repeats, "busy": a.busy,
                          "quiet_s": [round(r[0], 2) for r in runs["quiet"]],
                          "loaded_s": [round(r[0], 2) for r in runs["loaded"]],
                          "cap": a.cap if capped else None, "cap_s": round(capped[0][0], 2) if capped else None,
                          "rms_error_m": first[1]["rms_error_m"], "csv_sha256": first[2], "same": same}, a.json)
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
