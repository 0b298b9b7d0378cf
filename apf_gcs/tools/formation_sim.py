"""A formation offline: N rigid-body multirotors (the real vehicles' configuration: the preview
law, the multirotor attitude stage) about one mission target, each tracking its slot
(``core.formation``), every other vehicle one of its obstacles, besides the mission's own.

Deterministic, as ``offline.simulate`` is: the law every control period, the model every model
step, all vehicles stepped together (each sees the others where they were at the period's start,
as a live formation sees the positions it last received).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from apf_gcs.core.airframe import for_law
from apf_gcs.core.formation import Formation, FormationParams, KnownCourse, neighbours, slot_point
from apf_gcs.core.law import LawParams, VehicleScales
from apf_gcs.core.mission import Trajectory
from apf_gcs.core.models.rigidbody import RigidBodyModel
from apf_gcs.core.obstacles import ObstacleField, avoid_params_for
from apf_gcs.core.preview import PreviewParams, TrackingLaw

from .offline import NO_DISTURBANCES, Disturbances, MultirotorPilot, _substeps, _Wind
from apf_gcs.core.kinds import LawName


@dataclass(frozen=True)
class FormationResult:
    """t_s (T,); target_enu_m (T, 3); drones_enu_m and slots_enu_m (N, T, 3): each vehicle and the
    point of the slot it flew for; separation_m (T,): the nearest two vehicles' distance."""

    t_s: np.ndarray
    target_enu_m: np.ndarray
    drones_enu_m: np.ndarray
    slots_enu_m: np.ndarray
    separation_m: np.ndarray
    reassignments: int
    params: FormationParams
    tracking_from_s: float

    @property
    def slot_error_m(self) -> np.ndarray:
        return np.linalg.norm(self.drones_enu_m - self.slots_enu_m, axis=2)

    def summary(self) -> dict:
        """The formation's figures over the tracking window: each vehicle's slot RMS, the smallest
        separation, and the time any two vehicles spent nearer than the minimum."""
        w = self.t_s >= self.tracking_from_s
        err = self.slot_error_m[:, w]
        dt = float(np.median(np.diff(self.t_s))) if len(self.t_s) > 1 else 0.0
        return {"vehicles": int(self.drones_enu_m.shape[0]),
                "slot_rms_m": [float(np.sqrt(np.mean(e ** 2))) if e.size else math.nan for e in err],
                "min_separation_m": float(self.separation_m.min()) if len(self.separation_m) else math.inf,
                "inside_separation_s": float(np.sum(self.separation_m < self.params.min_separation_m) * dt),
                "reassignments": self.reassignments}


def _nearest_pair_m(positions: list) -> float:
    best = math.inf
    for i in range(len(positions)):
        for j in range(i + 1, len(positions)):
            best = min(best, math.dist(positions[i], positions[j]))
    return best


DEFAULT_FORMATION = FormationParams()


def simulate_formation(traj: Trajectory, slots_m: list, params: FormationParams = DEFAULT_FORMATION,
                       law_params: LawParams = LawParams(), preview: PreviewParams = PreviewParams(),
                       control_period_s: float = 0.05, model_step_s: float = 0.01,
                       disturbances: Disturbances = NO_DISTURBANCES, starts_enu_m: list | None = None,
                       duration_s: float | None = None) -> FormationResult:
    """Fly a formation offline. ``starts_enu_m``: where each vehicle starts (default: under its slot's
    point at t = 0, on the ground); ``duration_s``: shorter than the mission's, for benchmarks."""
    from dataclasses import replace

    n = len(slots_m)
    formation = Formation(slots_m, params)
    t0_target, t0_vel = traj.at(0.0)
    if starts_enu_m is None:
        h = math.atan2(t0_vel[1], t0_vel[0]) if math.hypot(t0_vel[0], t0_vel[1]) > 0 else 0.0
        starts_enu_m = [(*slot_point(t0_target, h, s, params.frame)[:2], traj.drone_start_m[2]) for s in slots_m]
    if len(starts_enu_m) != n:
        raise ValueError(f"{n} slots and {len(starts_enu_m)} start positions")
    sub = _substeps(control_period_s, model_step_s)
    rb = RigidBodyModel(model_step_s)
    scales = VehicleScales()
    avoid = avoid_params_for("multirotor", traj.avoidance)
    base = [ObstacleField(traj.obstacles, avoid) for _ in range(n)]
    laws = [TrackingLaw("preview", law_params, preview, scales, None, base[i]) for i in range(n)]
    pilots = [MultirotorPilot(for_law("preview", preview), rb, control_period_s, scales) for _ in range(n)]
    states = [rb.initial(p) for p in starts_enu_m]
    winds = [_Wind(replace(disturbances, seed=disturbances.seed + i), model_step_s,
                   np.random.default_rng(disturbances.seed + i)) for i in range(n)]
    steps = int(math.floor((duration_s or traj.duration_s) / control_period_s + 1e-9)) + 1
    course = KnownCourse(lambda t: traj.at(t)[0], params)  # as asked: the same course as the live hub's

    t_log, tgt_log = np.empty(steps), np.empty((steps, 3))
    drones, slots, sep = np.empty((n, steps, 3)), np.empty((n, steps, 3)), np.empty(steps)
    for k in range(steps):
        t = k * control_period_s
        target, target_v = traj.at(t)
        positions = [s.position_enu_m for s in states]
        seen = [(s.position_enu_m, s.velocity_enu_m_s) for s in states]
        aims = formation.update(t, target, target_v, positions, course(t))
        t_log[k], tgt_log[k], sep[k] = t, target, _nearest_pair_m(positions)
        demands = []
        for i, s in enumerate(states):
            drones[i, k], slots[i, k] = s.position_enu_m, aims[i][0]
            laws[i].set_obstacles(base[i].with_others(neighbours(i, seen, params)))
            offset = formation.slots_m[formation.assignment[i]]  # type: ignore[index]

            def ahead(dt: float, t=t, offset=offset):
                p, v = traj.at(t + dt)  # the slot's point then, on the course then
                return slot_point(p, course(t + dt), offset, params.frame), v

            out, _ = laws[i](t, s.position_enu_m, s.velocity_enu_m_s, s.yaw_enu_rad, aims[i][0], aims[i][1], ahead)
            demands.append(pilots[i].demand(t, out, s.velocity_enu_m_s, s.yaw_enu_rad))
        for _ in range(sub):
            for i in range(n):
                w = winds[i].step()
                states[i] = rb.step(states[i], demands[i], (0.0, 0.0, 0.0) if w is None else tuple(w.tolist()))
    return FormationResult(t_log, tgt_log, drones, slots, sep, formation.reassignments, params,
                           traj.start_delay_s)


def simulate_formation_command(traj: Trajectory, opts, out_dir) -> int:
    """``apf-gcs simulate`` on a mission with a ``formation``: every vehicle offline (the rigid-body
    multirotor, the preview law: the real vehicles' configuration), one figure with all of them, one
    CSV row per vehicle and period, and the formation's summary."""
    import json
    import sys
    from pathlib import Path

    from apf_gcs.core.errors import ObstacleMarginEntered

    from .figures import plot_runs

    assert traj.formation is not None
    slots, params = traj.formation
    if opts.model != "rigid-body" or opts.law.name() != LawName.PREVIEW:
        print("apf-gcs: note: a formation flies the rigid-body multirotor with the preview law (the real "
              "vehicles' configuration), whatever --model and --law say", file=sys.stderr)
    res = simulate_formation(traj, slots, params, opts.law.params(), opts.stage.preview(opts.law, "preview"),
                             opts.control_period_s, opts.model_step_s, opts.disturbances.disturbances())
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / f"{traj.name}.csv"
    with csv_path.open("w") as f:
        f.write("t_s,vehicle,slot_e_m,slot_n_m,slot_u_m,drone_e_m,drone_n_m,drone_u_m,slot_error_m\n")
        err = res.slot_error_m
        for k, t in enumerate(res.t_s):
            for i in range(res.drones_enu_m.shape[0]):
                s, d = res.slots_enu_m[i, k], res.drones_enu_m[i, k]
                f.write(f"{t:.3f},{i + 1},{s[0]:.4f},{s[1]:.4f},{s[2]:.4f},{d[0]:.4f},{d[1]:.4f},{d[2]:.4f},"
                        f"{err[i, k]:.4f}\n")
    labels = [f"vehicle {i + 1}" for i in range(len(slots))]
    png_path = plot_runs(out / f"{traj.name}.{opts.figure_format}",
                         f"{traj.name}: formation of {len(slots)} offline, slots in the {params.frame} frame, "
                         f"min separation {params.min_separation_m:g} m (error: each to its slot)",
                         res.t_s, res.target_enu_m, list(res.drones_enu_m), list(res.slot_error_m), labels,
                         traj.start_delay_s, traj.obstacles)
    summary = {"mission": traj.name, **res.summary(), "csv": str(csv_path.resolve()), "png": str(png_path.resolve())}
    if opts.json:
        print(json.dumps(summary))
    else:
        rms = ", ".join(f"{r:.3f}" for r in summary["slot_rms_m"])
        print(f"{traj.name}: formation of {len(slots)}; slot RMS {rms} m; nearest two "
              f"{summary['min_separation_m']:.2f} m (min {params.min_separation_m:g} m, "
              f"{summary['inside_separation_s']:.1f} s nearer)\n  log  {csv_path}\n  plot {png_path}")
    if summary["inside_separation_s"] > 0:
        error = ObstacleMarginEntered(f"two vehicles were nearer than {params.min_separation_m:g} m for "
                                      f"{summary['inside_separation_s']:.2f} s")
        print(f"apf-gcs: error: {error}", file=sys.stderr)
        return error.exit_code
    return 0
