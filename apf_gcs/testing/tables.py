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


def table(name: str):
    """Register the renderer of table ``name``: its JSON's content -> the markdown table."""
    def register(fn: Callable[[dict], str]) -> Callable[[dict], str]:
        RENDER[name] = fn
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


class TableError(ValueError):
    """A table that cannot be written: no renderer, or its JSON missing or not what the renderer reads."""


def rendered(name: str, results: Path = RESULTS) -> str:
    if name not in RENDER:
        raise TableError(f"table {name}: no renderer of that name (apf_gcs/testing/tables.py)")
    path = results / f"{name}.json"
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
