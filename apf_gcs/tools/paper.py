"""Reproduce the analogues of the paper's Figures 6-25 and a metrics table."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

from .figures import plot_runs
from apf_gcs.core.law import LawParams
from apf_gcs.core.mission import Trajectory, load_mission, packaged_missions
from .offline import simulate_batch

MISSIONS_DIR = packaged_missions()["rectangle"].parent  # the packaged missions: works from a wheel
BASE = LawParams()  # V_max 3.78, k_psi 1, k_Vh 1, |V_Cr| limit 1, R 0: the paper's defaults


@dataclass(frozen=True)
class Sweep:
    figure: str  # the paper's figure(s) this is the analogue of
    mission: str
    title: str
    field: str  # the LawParams field that varies
    values: tuple
    label: str
    overrides: tuple[LawParams, ...] = ()  # explicit runs instead of a one-field sweep


def _runs(s: Sweep) -> list[tuple[str, LawParams]]:
    if s.overrides:
        return list(zip(s.values, s.overrides, strict=True))
    return [(f"{s.label} = {v:g}", replace(BASE, **{s.field: v})) for v in s.values]


V_MAX = (0.7, 1.4, 2.1, 3.78)
K_YAW = (0.5, 1.0, 1.5, 2.0)
K_VH = (0.1, 0.5, 1.0, 1.5)
VCR = (0.5, 1.0, 2.0, 3.78)
DEAD = (0.0, 0.1, 0.25, 0.5, 1.0)

SWEEPS = (
    Sweep("fig06-08", "rectangle", "Rectangle, V_max sweep", "v_max_m_s", V_MAX, "V_max"),
    Sweep("fig07", "rectangle", "Rectangle, |V_Cr(x,y)| limit sweep", "vcr_limit_m_s", VCR, "|V_Cr| limit"),
    Sweep("fig10", "rectangle", "Rectangle, k_psi sweep", "k_yaw", K_YAW, "k_psi"),
    Sweep("fig11", "rectangle", "Rectangle, k_Vh sweep", "k_vh", K_VH, "k_Vh"),
    Sweep("fig12-13", "triangle", "Triangle, V_max sweep", "v_max_m_s", V_MAX, "V_max"),
    Sweep("fig15", "triangle", "Triangle, k_psi sweep", "k_yaw", K_YAW, "k_psi"),
    Sweep("fig16", "triangle", "Triangle, k_Vh sweep", "k_vh", K_VH, "k_Vh"),
    Sweep("fig17-18", "circle", "Circle, V_max sweep", "v_max_m_s", V_MAX, "V_max"),
    Sweep("fig20", "circle", "Circle, k_psi sweep", "k_yaw", K_YAW, "k_psi"),
    Sweep("fig21", "circle", "Circle, k_Vh sweep", "k_vh", K_VH, "k_Vh"),
    Sweep("fig22-23", "circle", "Circle, dead-zone radius sweep", "dead_zone_m", DEAD, "R [m]"),
    Sweep("fig24", "circle", "Circle, R = inf against V_max = 0", "", (
        "R = inf, V_max = 3.78", "R = 0, V_max = 0", "R = 0, V_max = 3.78"), "", (
        replace(BASE, dead_zone_m=math.inf), replace(BASE, v_max_m_s=0.0), BASE)),
    Sweep("fig25", "figure_eight", "Figure eight", "", ("R = 0, V_max = 3.78",), "", (BASE,)),
)


def reproduce(outdir: str | Path, missions_dir: Path = MISSIONS_DIR, fmt: str = "png",
              progress: bool | None = None) -> list[dict]:
    """Run every sweep, write one figure per sweep (``fmt``: png, svg or pdf) and
    ``metrics.md``; return the rows. ``progress``: a bar on stderr (None: if it is a terminal)."""
    from tqdm import tqdm

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    missions: dict[str, Trajectory] = {}
    rows = []
    bar = tqdm(SWEEPS, desc="apf-gcs paper", unit="figure", disable=None if progress is None else not progress)
    for s in bar:
        bar.set_postfix_str(s.figure)
        traj = missions.setdefault(s.mission, load_mission(missions_dir / f"{s.mission}.yaml"))
        runs = _runs(s)
        batch = simulate_batch(traj, [p for _, p in runs])
        png = outdir / f"{s.figure}-{s.mission}.{fmt}"
        plot_runs(png, f"{s.figure}: {s.title}", batch.t_s, batch.target_enu_m,
                  list(batch.drone_enu_m), list(batch.error_m), [label for label, _ in runs], traj.start_delay_s)
        for i, (label, _) in enumerate(runs):
            m = batch.metrics(i)
            rows.append({"figure": s.figure, "mission": s.mission, "run": label, "png": png.name, **m.as_dict()})
    write_table(outdir / "metrics.md", rows)
    return rows


def write_table(path: Path, rows: list[dict]) -> None:
    lines = [
        "| figure | mission | run | RMS [m] | mean [m] | p95 [m] | max [m] | max horiz. [m] | RMS vert. [m] |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['figure']} | {r['mission']} | {r['run']} | {r['rms_error_m']:.3f} | {r['mean_error_m']:.3f} "
            f"| {r['p95_error_m']:.3f} | {r['max_error_m']:.3f} | {r['max_horizontal_error_m']:.3f} "
            f"| {r['rms_vertical_error_m']:.3f} |")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
