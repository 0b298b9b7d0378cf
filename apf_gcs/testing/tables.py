"""The docs' measured tables, written from the benchmarks' own outputs: each figure has one place.

A benchmark or study writes what it measured as JSON into ``benchmarks/results/NAME.json`` (its ``--json``
flag); a page of docs/ holds the table between ``<!-- table NAME: ... -->`` and ``<!-- table end -->``.

    python -m apf_gcs.testing.tables          # which tables are stale
    python -m apf_gcs.testing.tables --write  # write every table into its page from its JSON

``tests/unit/test_docs.py`` fails while a page's table is not what its JSON renders to.
"""

from __future__ import annotations

import json
import re
import sys
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "benchmarks" / "results"
PAGES = (ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")))
BLOCK = re.compile(r"(<!-- table (?P<name>[a-z0-9-]+): [^>]*-->\n)(?P<body>.*?)(<!-- table end -->)", re.S)
RENDER: dict[str, Callable[[dict], str]] = {}
SOURCE: dict[str, str] = {}  # a table written from another's JSON (two views of one study): its JSON's name


def save(name: str, figures: dict, results: Path, merge_key: str | None = None) -> Path:
    """A benchmark's figures into ``results/NAME.json`` (with the commit measured), for its table; with
    ``merge_key``, under that key of the file, the others kept (one table of two runs: the controller's two
    outputs)."""
    import subprocess

    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip() or None
    path = results / f"{name}.json"
    body = {**figures, "commit": commit}
    if merge_key is not None:
        old = json.loads(path.read_text(encoding="utf-8")) if path.exists() else {}
        body = {**old, merge_key: body}
    results.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(body, indent=1) + "\n", encoding="utf-8")
    return path


def table(name: str, source: str | None = None):
    """Register the renderer of table ``name``: its JSON's content (``results/NAME.json``, or ``SOURCE.json``)
    -> the markdown table."""
    def register(fn: Callable[[dict], str]) -> Callable[[dict], str]:
        RENDER[name] = fn
        if source is not None:
            SOURCE[name] = source
        return fn
    return register


def _pct(share: float) -> str:
    return f"{100 * share:.1f} %"


def _md(head: list[str], align: str, rows: list[list[str]]) -> str:
    return "\n".join([f"| {' | '.join(head)} |", f"|{align}|", *(f"| {' | '.join(r)} |" for r in rows)]) + "\n"


@table("learned-shapes")
def _learned_shapes(r: dict) -> str:
    kinds = r["policies"]
    head = ["case", "teacher RMS (m)", "paper's law RMS (m)"]
    for k in kinds:
        head += [f"{k['label']} RMS (m)", "/ teacher", "net"]
    rows = []
    for c in r["cases"]:
        row = [c["case"], f"{c['teacher']:.3f}", f"{c['paper']:.3f}"]
        for k in kinds:
            p = c[k["key"]]
            row += [f"{p['rms']:.3f}", f"{p['rms'] / c['teacher']:.2f}", _pct(p["net"])]
        rows.append(row)
    return _md(head, "---|---:|---:" + "|---:|---:|---:" * len(kinds), rows)


@table("learned-random")
def _learned_random(r: dict) -> str:
    n = r["paths"]
    rows = [["the teacher (the preview law)" if r["teacher"] == "preview" else f"the teacher ({r['teacher']})",
             "1", "1", "1", f"{r['teacher_worse']} of {n}", ""]]
    for k in r["policies"]:
        rows.append([k["label"], f"{k['median']:.2f}", f"{k['p90']:.2f}", f"{k['max']:.2f}",
                     f"{k['worse']} of {n} ({k['both_worse']})", f"{_pct(k['net_median'])} ({_pct(k['net_mean'])})"])
    return _md(["policy", "ratio to the teacher: median", "p90", "max",
                "worse than the paper's law (where the teacher is too)", "the net's share of periods: median (mean)"],
               "---|---:|---:|---:|---:|---:", rows)


@table("learned-sitl")
def _learned_sitl(r: dict) -> str:
    names = {"ardupilot": "ArduCopter SITL", "px4": "PX4 SIH"}
    rows = []
    for f in r["flights"]:
        teacher, policy = f["teacher"], f["policy"]
        rows.append([names[f["kind"]], f["mission"].replace("_", " "), f"{f['speedup']:g}",
                     f"{teacher['rms']:.3f} m (exit {teacher['exit']})",
                     f"{policy['rms']:.3f} m (exit {policy['exit']})", f"{policy['rms'] / teacher['rms']:.2f}",
                     _pct(policy["net"])])
    return _md(["autopilot", "mission", "speed-up", "the teacher", "the policy", "/ teacher", "net"],
               "---|---|---:|---:|---:|---:|---:", rows)


@table("suite")
def _suite(r: dict) -> str:
    rows = []
    for run in r["runs"]:
        tests = f"{run['passed']} passed" + (f", {run['failed']} failed ({', '.join(run['failures'])})"
                                             if run["failed"] else "")
        if run.get("skipped"):
            tests += f", {run['skipped']} skipped"
        rows.append([run["commit"], "quiet" if not run["busy"] else f"beside {run['busy']} busy loops", tests,
                     f"{run['pytest_s']:.0f} s", f"{run['wall_s']:.0f} s" if run["wall_s"] is not None else "not timed",
                     "passed" if run["rc"] == 0 else "failed"])
    return _md(["commit", "the machine", "tests", "pytest", "all of .ci/run", ".ci/run"], "---|---|---|---:|---:|---",
               rows)


@table("core")
def _core(r: dict) -> str:
    return _md(["what", "target", "measured"], "---|---|---", [
        ["one law evaluation", "≤ 20 µs", f"{r['law_eval_us_median']:.2f} µs"],
        ["one 200 s scenario, 0.01 s model step", "≤ 0.5 s",
         f"{r['scenario_200s_wall_s_median']:.3f} s ({r['scenario_realtime_factor']:.0f}× real time)"],
        ["256 parameter sets × 200 s, vectorised", "≤ 5 s", f"{r['sweep_256x200s_wall_s_median']:.2f} s"],
        ["a learned policy's share of a period (its inputs, MLP and net)", "≤ 50 µs with its teacher law",
         f"+{r['policy_us_median']:.1f} µs ({r['law_eval_us_median'] + r['policy_us_median']:.1f} µs in all)"]])


@table("simulator")
def _simulator(r: dict) -> str:
    return _md(["what", "target", "measured"], "---|---|---", [
        ["messages per wall second", f"{r['wanted_msgs_per_wall_s']:.0f}", f"{r['msgs_per_wall_s']:.0f}"],
        ["rate error", "< 5 %", f"{r['rate_error_pct']:.2f} % (wall), {r['sim_time_rate_error_pct']:.2f} % (sim time)"],
        ["simulator CPU", "< 50 % of a core", _pct(r["cpu_core_fraction"])]])


@table("controller")
def _controller(r: dict) -> str:
    v, a = r["velocity"], r["attitude"]
    return _md(["what", "target", "velocity output", "attitude output"], "---|---|---|---", [
        ["latency, LOCAL_POSITION_NED in → setpoint out", "median ≤ 1 ms, p99 ≤ 3 ms",
         *(f"median {x['latency_ms_median']:.3f} ms, p99 {x['latency_ms_p99']:.3f} ms" for x in (v, a))],
        ["loop-period jitter", "p99 ≤ 2 ms",
         *(f"p99 {x['jitter_ms_p99']:.3f} ms (median {x['jitter_ms_median']:.3f} ms)" for x in (v, a))],
        ["apf-gcs CPU", "< 15 % of a core", *(_pct(x["cpu_core_fraction"]) for x in (v, a))]])


@table("lockstep")
def _lockstep(r: dict) -> str:
    def spread(walls: list[float]) -> str:
        med = sorted(walls)[len(walls) // 2]
        return f"{med:.2f} s ({min(walls):.2f}–{max(walls):.2f})" if len(walls) > 1 else f"{med:.2f} s"
    ratio = sorted(r["loaded_s"])[len(r["loaded_s"]) // 2] / sorted(r["quiet_s"])[len(r["quiet_s"]) // 2]
    n = len(r["quiet_s"]) + len(r["loaded_s"]) + (r["cap_s"] is not None)
    rows = [["wall seconds at `--speedup max`, quiet", "≤ 3 s", spread(r["quiet_s"])],
            [f"the same, beside {r['busy']} busy loops", "", f"{spread(r['loaded_s'])}; loaded / quiet {ratio:.2f}"]]
    if r["cap_s"] is not None:
        rows.append([f"wall seconds at `--speedup {r['cap']}` (a cap), quiet", "", f"{r['cap_s']:.2f} s"])
    rows.append(["the same summary figures and CSV (sha256) in every run", "every run",
                 (f"all {n}" if r["same"] else "**not all**") + f": RMS {r['rms_error_m']:.4f} m, CSV "
                 f"{r['csv_sha256']} ({r['commit']})"])
    return _md(["what", "target", "measured"], "---|---|---", rows)


AUTOPILOTS = {"ardupilot": "ArduCopter SITL", "px4": "PX4 SIH"}


def _matrix_configs(r: dict) -> list[dict]:
    return [v for k, v in r.items() if k != "commit" and isinstance(v, dict)]


def _matrix_setup(c: dict) -> str:
    """A configuration of the matrix: the documented files, and what was set over them."""
    over = [f"`{k} {v:g}`" for k, v in c["params"].items()] + (["the delay at the feed's latency"]
                                                                  if c["match_delay"] else [])
    return "the documented file" + (f", {', '.join(over)}" if over else "")


def _range(xs: list[float]) -> str:
    return f"{min(xs):.3f}–{max(xs):.3f} m" if xs else "none"


@table("indoor-matrix")
def _indoor_matrix(r: dict) -> str:
    rows = []
    for c in _matrix_configs(r):
        for kind in dict.fromkeys(x["kind"] for x in c["corners"]):
            corners = [x for x in c["corners"] if x["kind"] == kind]
            runs = [run for x in corners for run in x["runs"]]
            rows.append([AUTOPILOTS.get(kind, kind), _matrix_setup(c), f"{len(corners)} × {len(corners[0]['runs'])}",
                         str(sum(run["rc"] == 0 for run in runs)),
                         f"**{sum(x['passed'] == len(x['runs']) for x in corners)}**",
                         _range([t for x in corners for t in x["truth_rms"] if t is not None]),
                         _range([run["rms"] for run in runs if run["rms"] is not None]),
                         _range([run["apart_median"] for run in runs if run["apart_median"] is not None])])
    goal = _matrix_configs(r)[0]["goal_m"]
    return _md(["autopilot", "parameters", "corners × runs", "runs at exit 0", f"corners passing every run "
                f"(exit 0, truth RMS at most {goal:g} m)", "truth RMS", "apf-gcs's RMS (in its estimate)",
                "the estimate from the truth, median"], "---|---|---:|---:|---:|---:|---:|---:", rows)


@table("indoor-matrix-corners", source="indoor-matrix")
def _indoor_matrix_corners(r: dict) -> str:
    rows = []
    for c in _matrix_configs(r):
        for x in c["corners"]:
            runs = x["runs"]
            bad = "; ".join(sorted({f"exit {run['rc']}: {run['end']}" for run in runs if run["rc"] != 0}))
            truth = [t for t in x["truth_rms"] if t is not None]
            rms = [run["rms"] for run in runs if run["rms"] is not None]
            meds = sorted(run["apart_median"] for run in runs if run["apart_median"] is not None)
            rows.append([AUTOPILOTS.get(x["kind"], x["kind"]), _matrix_setup(c), str(x["corner"]), x["feed"],
                         f"{x['passed']}/{len(runs)}" + (f" ({bad})" if bad else ""),
                         f"{max(truth):.3f}" if truth else "none", f"{max(rms):.3f}" if rms else "none",
                         f"{meds[len(meds) // 2]:.3f}" if meds else "none"])
    return _md(["autopilot", "parameters", "#", "feed", "runs passing", "truth RMS, worst (m)",
                "apf-gcs's RMS, worst (m)", "the estimate from the truth, median (m)"],
               "---|---|---:|---|---|---:|---:|---:", rows)


class TableError(ValueError):
    """A table that cannot be written: no renderer, or its JSON missing or not what the renderer reads."""


def rendered(name: str, results: Path = RESULTS) -> str:
    if name not in RENDER:
        raise TableError(f"table {name}: no renderer of that name (apf_gcs/testing/tables.py)")
    path = results / f"{SOURCE.get(name, name)}.json"
    try:
        return RENDER[name](json.loads(path.read_text(encoding="utf-8")))
    except OSError as exc:
        raise TableError(f"table {name}: {path}: {exc.strerror} (its benchmark's --json writes it)") from None
    except (ValueError, KeyError, TypeError) as exc:
        raise TableError(f"table {name}: {path}: not what the table reads ({type(exc).__name__}: {exc})") from None


def tables(pages=PAGES) -> list[tuple[Path, str, str]]:
    """Every table block of the pages: (page, name, its body now)."""
    return [(page, m["name"], m["body"]) for page in pages
            for m in BLOCK.finditer(page.read_text(encoding="utf-8"))]


def stale(pages=PAGES, results: Path = RESULTS) -> list[str]:
    """The tables whose page differs from what their JSON renders to, as "page: name"."""
    return [f"{page.name}: {name}" for page, name, body in tables(pages) if body != rendered(name, results)]


def write(pages=PAGES, results: Path = RESULTS) -> None:
    for page in pages:
        text = page.read_text(encoding="utf-8")
        new = BLOCK.sub(lambda m: m[1] + rendered(m["name"], results) + m[4], text)
        if new != text:
            page.write_text(new, encoding="utf-8")


def main(argv: list[str], pages=PAGES, results: Path = RESULTS) -> int:
    """``--write``: every table into its page; then the stale ones, listed. A table that cannot be written is a
    one-line error, exit 2, its page left as it was."""
    try:
        if "--write" in argv:
            write(pages, results)
        print("\n".join(stale(pages, results)) or "every table is what its JSON says")
    except TableError as exc:
        print(f"tables: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
