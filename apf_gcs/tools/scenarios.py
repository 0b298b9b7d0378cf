"""Random flights of the law, for its learning data set (``apf-gcs dataset``) and its learned policy's
held-out tests (``apf-gcs train``).

One seed, one scenario, deterministic: a target path (a random smooth one, or one of the paper's four
shapes), the vehicle model, the law and the output, and the disturbances. The random paths are the
mission format's own segments, so every scenario is also a mission file (``Scenario.doc``):

* lines at 0.2-3 m/s, turning 0-150 degrees either way at their start (a sharp corner, or none);
* arcs of 1-4 m radius through 45-270 degrees, either way (turns);
* holds of 1-4 s (stops), climbs and descents of 0.3-1 m (steps);
* 4 to 8 segments after a 5 s start, the whole within about 15 m of the start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from apf_gcs.core.kinds import LawName, Output
from apf_gcs.core.mission import Trajectory, compile_mission, packaged_missions

PAPER_SHAPES = ("rectangle", "triangle", "circle", "figure_eight")
MODELS = ("ardrone", "rigid-body")
SPEEDS_M_S = (0.2, 3.0)
RANGE_M = 15.0  # a segment that would take the path further from the start turns back instead
PAPER_SHARE = 0.2  # of the scenarios, the paper's shapes (their first minute: one lap or more)


@dataclass(frozen=True)
class Scenario:
    """One flight of the data set: what flies, where, and in what air."""

    seed: int
    shape: str  # "random", or one of PAPER_SHAPES
    doc: dict  # the mission document (a paper shape's: cut to ``duration_s``)
    model: str  # MODELS
    law: str  # LawName
    output: str  # Output
    wind_m_s: float
    wind_from_deg: float
    gust_m_s: float  # (the target is the mission's: the preview law looks ahead on it)

    def trajectory(self) -> Trajectory:
        return compile_mission(self.doc, f"scenario-{self.seed}")


def random_path(rng: np.random.Generator) -> list[dict]:
    """4 to 8 segments of the mission format from the start at the origin, first heading random."""
    at, heading = np.zeros(2), float(rng.uniform(-math.pi, math.pi))
    segments: list[dict] = []
    for _ in range(int(rng.integers(4, 9))):
        kind = rng.choice(["line", "line", "arc", "hold", "climb"])
        speed = float(rng.uniform(*SPEEDS_M_S))
        if kind == "hold":
            segments.append({"hold": {"duration_s": round(float(rng.uniform(1.0, 4.0)), 2)}})
        elif kind == "climb":
            dz = float(rng.uniform(0.3, 1.0)) * (1 if rng.random() < 0.5 else -1)
            segments.append({"climb": {"dz_m": round(dz, 3), "speed_m_s": round(min(speed, 0.8), 3)}})
        elif kind == "line":
            heading += math.radians(float(rng.uniform(0.0, 150.0))) * (1 if rng.random() < 0.5 else -1)
            length = float(rng.uniform(2.0, 8.0))
            end = at + length * np.array([math.cos(heading), math.sin(heading)])
            if np.linalg.norm(end) > RANGE_M:  # back toward the start
                heading = math.atan2(-at[1], -at[0])
                end = at + length * np.array([math.cos(heading), math.sin(heading)])
            at = end
            segments.append({"line": {"to_m": [round(float(x), 3) for x in at], "speed_m_s": round(speed, 3)}})
        else:
            radius = float(rng.uniform(1.0, 4.0))
            sign = 1 if rng.random() < 0.5 else -1  # counter-clockwise (a left turn) or clockwise
            centre = at + radius * np.array([math.cos(heading + sign * math.pi / 2),
                                             math.sin(heading + sign * math.pi / 2)])
            angle = float(rng.uniform(45.0, 270.0)) * sign
            rel = at - centre
            turn = math.radians(angle)
            at = centre + np.array([rel[0] * math.cos(turn) - rel[1] * math.sin(turn),
                                    rel[0] * math.sin(turn) + rel[1] * math.cos(turn)])
            heading += turn
            segments.append({"arc": {"center_m": [round(float(x), 3) for x in centre],
                                     "angle_deg": round(angle, 2), "speed_m_s": round(speed, 3)}})
    return segments


def scenario(seed: int, paper_share: float = PAPER_SHARE) -> Scenario:
    """The scenario of a seed."""
    rng = np.random.default_rng([seed, 0x5CE7])
    if rng.random() < paper_share:
        shape = PAPER_SHAPES[int(rng.integers(len(PAPER_SHAPES)))]
        import yaml

        doc = yaml.safe_load(packaged_missions()[shape].read_text())
        doc["duration_s"] = min(float(doc.get("duration_s", 200.0)), 60.0 + float(doc.get("start_delay_s", 0.0)))
    else:
        shape = "random"
        height = round(float(rng.uniform(1.0, 2.0)), 2)
        doc = {"name": f"scenario-{seed}", "start_m": [0.0, 0.0, height], "drone_start_m": [0.0, 0.0, 0.0],
               "start_delay_s": 5.0, "path": random_path(rng)}
    model = MODELS[int(rng.integers(2))]
    law = (LawName.PAPER, LawName.PREVIEW)[int(rng.integers(2))].value
    output = (Output.ATTITUDE, Output.VELOCITY)[int(rng.integers(2))].value
    windy = rng.random() < 0.5
    wind = float(rng.uniform(0.0, 1.5)) if windy else 0.0
    gust = float(rng.uniform(0.0, 0.4)) if windy else 0.0
    return Scenario(seed, shape, doc, model, law, output, round(wind, 3), round(float(rng.uniform(0, 360)), 1),
                    round(gust, 3))
