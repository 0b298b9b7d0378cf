"""The suite's time: ``bash .ci/run`` (the README's test command, mypy, ruff, the wheel check) on a fresh clone
of this repository's HEAD, quiet or beside busy loops, as docs/performance.md quotes it.

    python benchmarks/perf/suite_time.py [--runs 1] [--busy 0] [--json benchmarks/results] [--keep DIR]

``--busy N``: N busy loops (``python3 -c 'while 1: pass'``) on the cores for the whole run. A failed run's log is
kept (in ``--keep``, else the temporary folder's ``apf-suite-logs/``) and its path said. Each run's tests
passed and failed, pytest's seconds and the wall's, and the slowest tests, are printed, and with ``--json``
appended to ``suite.json`` (each with the commit it ran; prune the old ones by hand), which docs/performance.md's
table is written from (``python -m apf_gcs.testing.tables --write``).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SUMMARY = re.compile(r"^(?:(?P<failed>\d+) failed, )?(?P<passed>\d+) passed(?:, (?P<skipped>\d+) skipped)?.* in "
                     r"(?P<s>[0-9.]+)s", re.M)
SLOW = re.compile(r"^(?P<s>[0-9.]+)s call\s+(?P<test>\S+)", re.M)


def one_run(busy: int, keep: Path | None) -> dict:
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True, check=True).stdout.strip()
    # beside this repository, as CI's clean clone is: the SITL tier finds ../shared from there
    work = Path(tempfile.mkdtemp(prefix="apf-suite-", dir=ROOT.parent))
    clone = work / "repo"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
    shared = ROOT.parent / "shared"
    durations = work / "durations.json"  # each test's time and worker (tests/conftest.py)
    env = {**os.environ, "CI": "true", "APF_DURATIONS": str(durations)}
    for var, where in (("APF_ARDUPILOT_SITL", shared / "ardupilot-sitl" / "arducopter"),
                       ("APF_PX4_SITL", shared / "px4-sitl")):
        if var not in env and where.exists():
            env[var] = str(where)
    loops = [subprocess.Popen([sys.executable, "-c", "while 1: pass"]) for _ in range(busy)]
    log = (keep or work) / f"suite-{commit}-busy{busy}-{int(time.time())}.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    start = time.monotonic()
    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    try:
        with log.open("w") as out:
            rc = subprocess.run(["bash", ".ci/run"], cwd=clone, stdout=out, stderr=subprocess.STDOUT,
                                env=env, timeout=7200).returncode
    finally:
        for p in loops:
            p.kill()
    wall = time.monotonic() - start
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)  # the run's processes, all reaped (not the busy loops)
    cpu_s = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
    text = log.read_text(errors="replace")
    found = SUMMARY.search(text)
    run = {"commit": commit, "busy": busy, "rc": rc, "wall_s": round(wall, 1), "cpu_s": round(cpu_s, 1),
           "cores_busy": round(cpu_s / wall, 2),  # the run's own CPU seconds per wall second (2 cores: at most 2)
           "passed": int(found["passed"]) if found else 0, "failed": int(found["failed"] or 0) if found else None,
           "skipped": int(found["skipped"] or 0) if found else None, "pytest_s": float(found["s"]) if found else None,
           "failures": re.findall(r"^_+ (test\S+) _+$", text, re.M),
           "slowest": [{"test": m["test"], "s": float(m["s"])} for m in SLOW.finditer(text)][:5]}
    run.update(time_by_tier_and_worker(durations))
    if durations.exists():  # every test's seconds, kept beside the logs: where a run's time went
        kept = keep or Path(tempfile.gettempdir()) / "apf-suite-logs"
        kept.mkdir(parents=True, exist_ok=True)
        run["durations"] = str(shutil.copy(durations, kept / f"durations-{commit}-busy{busy}-{int(time.time())}.json"))
    if keep is None and rc != 0:  # a failed run's log is kept, always: it is the only word of why
        kept = Path(tempfile.gettempdir()) / "apf-suite-logs"
        kept.mkdir(exist_ok=True)
        log = Path(shutil.move(str(log), str(kept / log.name)))
    if rc != 0 or keep is not None:
        run["log"] = str(log)
        print(f"the run's log: {log}", file=sys.stderr)
    if keep is None:
        shutil.rmtree(work, ignore_errors=True)
    return run


def time_by_tier_and_worker(durations: Path) -> dict:
    """The tests' seconds summed by tier (tests/<tier>/) and by pytest-xdist worker; {} without the file."""
    try:
        tests = json.loads(durations.read_text())
    except (OSError, ValueError):
        return {}
    tiers: dict[str, float] = {}
    workers: dict[str, float] = {}
    for nodeid, t in tests.items():
        tier = nodeid.split("/")[1] if nodeid.count("/") >= 2 else "other"
        tiers[tier] = round(tiers.get(tier, 0.0) + t["s"], 1)
        workers[str(t["worker"])] = round(workers.get(str(t["worker"]), 0.0) + t["s"], 1)
    return {"tiers_s": tiers, "workers_s": workers}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=1)
    ap.add_argument("--busy", type=int, default=0, help="busy loops beside each run")
    ap.add_argument("--json", type=Path, help="append the runs to DIR/suite.json")
    ap.add_argument("--keep", type=Path, help="keep each run's log here")
    a = ap.parse_args()
    for _ in range(a.runs):
        run = one_run(a.busy, a.keep)
        print(json.dumps(run), flush=True)
        if a.json is not None:
            path = a.json / "suite.json"
            old = json.loads(path.read_text()) if path.exists() else {"runs": []}
            runs = old["runs"] + [run]
            a.json.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps({"runs": runs}, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
