"""Random formation scenes for the offline separation runs: slots, the homes the vehicles boot from, and
a target on a sharp-cornered path; the judgement of one run (did two vehicles come nearer than the
minimum separation).

The scene's domain, which the property holds on: 2 to 5 slots at least 1.5 m apart within 4 m of the
target, in the heading frame or ENU; the minimum separation 1.0 m; the homes (on the ground) in a line
along the first leg, across it, closer together than the slots (1.2 m apart, the minimum 1.0 m), scattered, or under the
slots; a polyline of 3 to 5 legs, 4 to 10 m each, turning 60 to 150 deg at every corner, at 0.3 to
1.5 m/s. One seed, one scene, deterministic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from apf_gcs.core.formation import FormationParams
from apf_gcs.core.mission import compile_mission
from apf_gcs.tools.formation_sim import simulate_formation

HOMES = ("along", "across", "close", "scattered", "slots")
MIN_SEPARATION_M = 1.0
ALT_M = 1.5


@dataclass(frozen=True)
class FormationScene:
    seed: int
    doc: dict  # the mission document: the path
    slots_m: list[tuple[float, float, float]]
    frame: str
    homes: str
    starts_enu_m: list[tuple[float, float, float]] | None  # None: under the slots


@dataclass(frozen=True)
class FormationVerdict:
    seed: int
    vehicles: int
    frame: str
    homes: str
    min_separation_m: float
    inside_s: float
    slot_rms_m: float  # the worst vehicle's, from the target's start

    @property
    def ok(self) -> bool:
        return self.inside_s == 0.0 and self.min_separation_m >= MIN_SEPARATION_M


def corners(rng: np.random.Generator, legs: int) -> list[list[float]]:
    """A polyline from the origin, first leg east, turning 60-150 deg (either way) at every corner."""
    points, heading, at = [[0.0, 0.0]], 0.0, (0.0, 0.0)
    for k in range(legs):
        if k:
            heading += math.radians(float(rng.uniform(60, 150))) * (1 if rng.random() < 0.5 else -1)
        length = float(rng.uniform(4, 10))
        at = (at[0] + length * math.cos(heading), at[1] + length * math.sin(heading))
        points.append([at[0], at[1]])
    return points


def _homes(rng: np.random.Generator, kind: str, n: int, start: tuple[float, float]) -> list[tuple[float, float, float]]:
    side = float(rng.uniform(3, 6)) * (1 if rng.random() < 0.5 else -1)  # the line: this far off the start
    if kind == "along":
        return [(start[0] + 4.0 * k - 4.0 * (n - 1) / 2, start[1] + side, 0.0) for k in range(n)]
    if kind == "across":
        return [(start[0] + side, start[1] + 4.0 * k - 4.0 * (n - 1) / 2, 0.0) for k in range(n)]
    if kind == "close":
        return [(start[0] + 1.2 * k, start[1] + side, 0.0) for k in range(n)]
    out: list[tuple[float, float, float]] = []
    while len(out) < n:  # scattered: anywhere within 8 m of the start, 1.2 m apart
        p = (start[0] + float(rng.uniform(-8, 8)), start[1] + float(rng.uniform(-8, 8)), 0.0)
        if all(math.dist(p, q) >= 1.2 for q in out):
            out.append(p)
    return out


def formation_scene(seed: int) -> FormationScene:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 6))
    slots: list[tuple[float, float, float]] = []
    while len(slots) < n:
        s = (float(rng.uniform(-4, 4)), float(rng.uniform(-4, 4)), 0.0)
        if all(math.dist(s, q) >= 1.5 for q in slots):
            slots.append(s)
    frame = ("heading", "enu")[int(rng.integers(2))]
    homes = HOMES[int(rng.integers(len(HOMES)))]
    path = corners(rng, int(rng.integers(3, 6)))
    speed = float(rng.uniform(0.3, 1.5))
    length = sum(math.dist(a, b) for a, b in zip(path[:-1], path[1:], strict=True))
    doc = {"name": f"formation-scene-{seed}", "start_m": [0, 0, ALT_M], "drone_start_m": [0, 0, 0],
           "start_delay_s": 15, "speed_m_s": speed, "duration_s": 15 + length / speed + 5,
           "path": [{"polyline": {"points_m": path}}]}
    starts = None if homes == "slots" else _homes(rng, homes, n, (0.0, 0.0))
    return FormationScene(seed, doc, slots, frame, homes, starts)


def judge_formation(s: FormationScene) -> FormationVerdict:
    """Fly one scene offline (``tools.formation_sim``) and judge it."""
    traj = compile_mission(s.doc, s.doc["name"])
    res = simulate_formation(traj, list(s.slots_m), FormationParams(min_separation_m=MIN_SEPARATION_M,
                                                                    frame=s.frame), starts_enu_m=s.starts_enu_m)
    summary = res.summary()
    worst = max((r for r in summary["slot_rms_m"] if math.isfinite(r)), default=math.nan)
    return FormationVerdict(s.seed, len(s.slots_m), s.frame, s.homes, summary["min_separation_m"],
                            summary["inside_separation_s"], worst)
