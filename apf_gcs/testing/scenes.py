"""Random obstacle scenes for the offline safety runs: a field of obstacles, a target that
drives through it, wind and noise, and the judgement of one run (was a margin crossed, was
the vehicle trapped).

The scene's domain, which the property holds on: 1 to 5 obstacles (vertical cylinders,
spheres, boxes, convex no-fly zones) whose margins and reaches do not touch each other, so
that every gap between them can be flown; a target whose waypoints are clear of every reach
(its path between them may cross any obstacle: the vehicle must go round while the target
drives through); the drone starting clear; a steady wind (with gusts of 30 %) that the configuration can hold
against (MAX_WIND_M_S). One seed, one scene, deterministic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from apf_gcs.core.mission import compile_mission
from apf_gcs.core.obstacles import VEHICLE_AVOID, AvoidParams, ObstacleField
from apf_gcs.tools.offline import Disturbances, simulate

AREA_M = 10.0  # the scene: +-AREA_M about the origin
ALT_M = 1.5
CONFIGS = (  # (model, law, output): what real vehicles and the bundled AR Drone fly
    ("rigid-body", "preview", "attitude"),
    ("ardrone", "paper", "velocity"),
    ("ardrone", "paper", "attitude"),
    ("ardrone", "preview", "attitude"),
)
# the strongest steady wind of a scene, m/s: what each configuration holds against near an obstacle.
# The paper's attitude output has no integral action: a steady wind drifts it at a speed that only the
# filter's bound on the measured speed takes back in part (0.5 m/s of wind crossed margins by 0.2 m); it
# is the paper's indoor configuration, and its scenes have none. The AR Drone's velocity output and
# preview law rotate their speed with the body as they yaw (the identified model) and crossed margins by
# 0.1-0.4 m in 1.4-2.3 m/s of wind; in 1 m/s the velocity output crossed 5 of 2,446 with the filter's
# excess gain 1, none with the AR Drone's 3 (the 10,000-run sweep, docs/obstacles.md). The multirotor holds in 2.5 m/s
MAX_WIND_M_S = {("ardrone", "paper", "attitude"): 0.0, ("ardrone", "paper", "velocity"): 1.0,
                ("ardrone", "preview", "attitude"): 1.0, ("rigid-body", "preview", "attitude"): 2.5}
TRAPPED_ERROR_M = 1.0  # trapped: this far from a reachable target ...
TRAPPED_SPEED_M_S = 0.2  # ... and slower than this


@dataclass(frozen=True)
class Scene:
    seed: int
    doc: dict  # the mission document (YAML's content): the path and the obstacles
    disturbances: Disturbances
    config: tuple[str, str, str]


@dataclass(frozen=True)
class Verdict:
    seed: int
    config: tuple[str, str, str]
    min_clearance_m: float  # the vehicle's smallest distance to any margin (< 0: crossed)
    inside_s: float  # how long it was inside a margin
    trapped_s: float  # the longest time slow and far from a reachable target
    rms_error_m: float

    @property
    def ok(self) -> bool:
        return self.inside_s == 0.0 and self.min_clearance_m >= 0.0 and self.trapped_s <= 10.0


def _obstacle(rng: np.random.Generator, center: tuple[float, float], size: float, margin: float) -> dict:
    kind = ("cylinder", "sphere", "box", "no_fly")[int(rng.integers(4))]
    cx, cy = center
    if kind == "cylinder":
        return {"cylinder": {"center_m": [cx, cy], "radius_m": size, "margin_m": margin}}
    if kind == "sphere":
        return {"sphere": {"center_m": [cx, cy, ALT_M + float(rng.uniform(-0.5, 0.5))], "radius_m": size,
                           "margin_m": margin}}
    if kind == "box":
        hx, hy = size * float(rng.uniform(0.2, 1.0)), size * float(rng.uniform(0.2, 1.0))
        return {"box": {"min_m": [cx - hx, cy - hy, 0.0], "max_m": [cx + hx, cy + hy, 4.0], "margin_m": margin}}
    angles = np.sort(rng.uniform(0, 2 * math.pi, int(rng.integers(3, 7))))
    if np.max(np.diff(np.concatenate([angles, angles[:1] + 2 * math.pi]))) > math.pi * 0.95:
        angles = np.linspace(0, 2 * math.pi, 5, endpoint=False) + float(rng.uniform(0, 1))  # keep it fat
    points = [[cx + size * math.cos(a), cy + size * math.sin(a)] for a in angles]
    return {"no_fly": {"points_m": points, "floor_m": 0.0, "ceiling_m": 4.0, "margin_m": margin}}


def scene(seed: int, configs: tuple[tuple[str, str, str], ...] = CONFIGS) -> Scene:
    rng = np.random.default_rng(seed)
    reach = max(v["influence_m"] for v in VEHICLE_AVOID.values())  # the longest vehicle's
    placed: list[tuple[float, float, float]] = []  # (x, y, radius of the margin and the reach)
    start = (float(rng.uniform(-AREA_M, AREA_M)), float(rng.uniform(-AREA_M, AREA_M)))
    obstacles: list[dict] = []
    wanted = int(rng.integers(1, 6))
    for _ in range(200):  # tries
        if len(obstacles) == wanted:
            break
        size, margin = float(rng.uniform(0.3, 2.0)), float(rng.uniform(0.3, 1.0))
        c = (float(rng.uniform(-AREA_M, AREA_M)), float(rng.uniform(-AREA_M, AREA_M)))
        keep = size + margin + reach
        if math.dist(c, start) < keep + 0.5 or any(math.dist(c, (x, y)) < keep + r for x, y, r in placed):
            continue
        placed.append((*c, keep))
        obstacles.append(_obstacle(rng, c, size, margin))
    waypoints: list[tuple[float, float]] = []
    while len(waypoints) < int(rng.integers(2, 6)):
        w = (float(rng.uniform(-AREA_M, AREA_M)), float(rng.uniform(-AREA_M, AREA_M)))
        if all(math.dist(w, (x, y)) > r + 0.5 for x, y, r in placed):
            waypoints.append(w)
    speed = float(rng.uniform(0.3, 3.0))
    doc = {"name": f"scene-{seed}", "start_m": [*start, ALT_M], "drone_start_m": [*start, ALT_M],
           "speed_m_s": speed, "obstacles": obstacles,
           "path": [{"hold": {"duration_s": 1.0}}, {"polyline": {"points_m": [list(start), *map(list, waypoints)]}},
                    {"hold": {"duration_s": 20.0}}]}
    config = configs[int(rng.integers(len(configs)))]
    wind = float(rng.uniform(0.0, MAX_WIND_M_S[config]))
    d = Disturbances(wind_m_s=wind, wind_from_deg=float(rng.uniform(0, 360)), gust_m_s=wind * 0.3,
                     target_noise_m=float(rng.choice([0.0, 0.02, 0.05])),
                     telemetry_loss=float(rng.choice([0.0, 0.05, 0.1])), seed=seed)
    return Scene(seed, doc, d, config)


def judge(s: Scene, avoid: AvoidParams | None = None) -> Verdict:
    """Fly one scene offline and judge it (``avoid``: None, the model's own parameters)."""
    traj = compile_mission(s.doc, s.doc["name"])
    model, law, output = s.config
    r = simulate(traj, model=model, law=law, output=output, disturbances=s.disturbances, avoid=avoid)
    log = r.log
    t, target, drone, vel, err = log[:, 0], log[:, 1:4], log[:, 7:10], log[:, 10:13], log[:, -1]
    field = ObstacleField(traj.obstacles)
    clearance = np.array([field.clearance_m(tuple(p)) for p in drone])
    reachable = np.array([field.clearance_m(tuple(p)) >= 0.0 for p in target])
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    slow = (err > TRAPPED_ERROR_M) & (np.linalg.norm(vel[:, :2], axis=1) < TRAPPED_SPEED_M_S) & reachable
    longest = run = 0
    for flag in slow:
        run = run + 1 if flag else 0
        longest = max(longest, run)
    return Verdict(s.seed, s.config, float(clearance.min()), float(np.sum(clearance < 0.0) * dt),
                   longest * dt, r.metrics.rms_error_m)
