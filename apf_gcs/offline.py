"""The offline closed loop: the law against the AR Drone model (or a rigid-body
multirotor), no MAVLink.

Deterministic: a fixed model step, the law evaluated every control period
with the commands held in between (a zero-order hold, as a real controller
does), the target sampled from the mission at the same instants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from apf_sim import autopilot
from apf_sim.model import PSI, ArDroneModel, ModelParams

from . import frames
from .fence import Fence
from .law import BatchParams, LawParams, VehicleScales, track, track_batch
from .metrics import Metrics, log_row, metrics
from .mission import Trajectory


@dataclass(frozen=True)
class SimResult:
    trajectory: Trajectory
    params: LawParams
    log: np.ndarray  # (steps, len(LOG_COLUMNS))
    metrics: Metrics


def _substeps(control_period_s: float, model_step_s: float) -> int:
    if not (math.isfinite(control_period_s) and control_period_s > 0):
        raise ValueError(f"control period must be a finite number > 0 s, got {control_period_s!r}")
    n = round(control_period_s / model_step_s)
    if n < 1 or abs(n * model_step_s - control_period_s) > 1e-9:
        raise ValueError(
            f"control period {control_period_s:g} s must be a whole multiple of the model step {model_step_s:g} s")
    return n


def simulate(
    traj: Trajectory,
    params: LawParams = LawParams(),
    scales: VehicleScales = VehicleScales(),
    control_period_s: float = 0.05,
    model_step_s: float = 0.01,
    model_params: ModelParams = ModelParams(),
    output: str = "attitude",
    fence: Fence | None = None,
    model: str = "ardrone",
    airframe: str = "auto",
) -> SimResult:
    """Fly one mission offline with the scalar law (``fence``: about the drone's start, the
    target kept inside it, as in flight).

    output: "attitude" sends the law's four commands straight to the model (the
    paper); "velocity" sends its velocity setpoint through the simulator's
    onboard autopilot (sim/autopilot.py), run at every model step as apf-sim does.
    model: "ardrone" (the paper's identified model) or "rigid-body" (a 1.5 kg multirotor,
    the paper's eqs. 1-10). airframe: the attitude output's stage, "auto" being the model's own
    ("ardrone" on the AR Drone model; "multirotor" on the rigid body, where "ardrone" shows what the
    paper's tilt-as-speed mapping does to a vehicle with little drag).
    """
    if output not in ("attitude", "velocity"):
        raise ValueError(f"output must be 'attitude' or 'velocity', got {output!r}")
    if model == "rigid-body":
        return _simulate_rigid_body(traj, params, scales, control_period_s, model_step_s, output, fence,
                                    "multirotor" if airframe == "auto" else airframe)
    if model != "ardrone":
        raise ValueError(f"model must be 'ardrone' or 'rigid-body', got {model!r}")
    if airframe == "multirotor":
        raise ValueError("the multirotor stage flies the rigid-body model (--model rigid-body); the AR Drone "
                         "model takes the paper's commands")
    sub = _substeps(control_period_s, model_step_s)
    drone = ArDroneModel(model_step_s, model_params)
    state = drone.initial(1, traj.drone_start_m)
    steps = int(math.floor(traj.duration_s / control_period_s + 1e-9)) + 1
    rows = []
    home_fence = fence.at(traj.drone_start_m[0], traj.drone_start_m[1]) if fence is not None else None
    cmd = np.zeros((1, 4))
    integral = autopilot.NO_INTEGRAL  # of the onboard velocity loop (velocity output)
    for k in range(steps):
        t = k * control_period_s
        pos = tuple(state.position_enu_m[0].tolist())
        vel = tuple(state.velocity_enu_m_s[0].tolist())
        yaw = float(state.lin[0, 6])
        tgt, tgt_v = traj.at(t)
        tracked, tracked_v = (tgt, tgt_v) if home_fence is None else home_fence.clamp(tgt, tgt_v)[:2]
        out = track(pos, yaw, tracked, tracked_v, params, scales, home_fence)
        rows.append(log_row(t, tgt, tgt_v, pos, vel, yaw, out))
        if output == "attitude":
            cmd[0] = out.commands.as_tuple()
            state = drone.advance(state, cmd, sub)
            continue
        sp = out.velocity
        for _ in range(sub):
            ground = (float(state.vxy_enu_m_s[0, 0]), float(state.vxy_enu_m_s[0, 1]))
            cmd[0], integral = autopilot.velocity_commands(sp.velocity_enu_m_s, sp.yaw_rate_enu_rad_s,
                                                           float(state.lin[0, PSI]), ground, integral, model_step_s)
            state = drone.step(state, cmd)
    log = np.asarray(rows)
    return SimResult(traj, params, log, metrics(log, traj.start_delay_s))


def _simulate_rigid_body(traj: Trajectory, params: LawParams, scales: VehicleScales, control_period_s: float,
                         model_step_s: float, output: str, fence: Fence | None, airframe: str) -> SimResult:
    """The same loop against the rigid-body multirotor. Attitude output: the law's V_C through the
    multirotor stage, its thrust read as ArduPilot reads it (a climb-rate demand). Velocity output: the
    law's velocity setpoint through an autopilot's velocity loop (the same stage without feed-forward,
    at every model step)."""
    from apf_sim.rigidbody import Demand, RigidBodyModel

    from .airframe import MultirotorParams, MultirotorStage

    sub = _substeps(control_period_s, model_step_s)
    rb = RigidBodyModel(model_step_s)
    climb = rb.p.climb_max_m_s
    stage = MultirotorStage(MultirotorParams(climb_up_m_s=climb, climb_down_m_s=climb), "climb-rate",
                            control_period_s)
    autopilot_loop = MultirotorStage(MultirotorParams(feed_forward=False, climb_up_m_s=climb, climb_down_m_s=climb),
                                     "climb-rate", model_step_s)
    state = rb.initial(traj.drone_start_m)
    steps = int(math.floor(traj.duration_s / control_period_s + 1e-9)) + 1
    home_fence = fence.at(traj.drone_start_m[0], traj.drone_start_m[1]) if fence is not None else None
    rows = []

    def demand(sp) -> Demand:
        roll_left, pitch_fwd = frames.tilt_mavlink_to_flu(sp.roll_rad, sp.pitch_rad)
        return Demand(roll_left, pitch_fwd, frames.yaw_rate_ned_to_enu(sp.yaw_rate_rad_s),
                      (sp.thrust - 0.5) / 0.5 * climb)

    for k in range(steps):
        t = k * control_period_s
        pos, vel, yaw = state.position_enu_m, state.velocity_enu_m_s, state.yaw_enu_rad
        tgt, tgt_v = traj.at(t)
        tracked, tracked_v = (tgt, tgt_v) if home_fence is None else home_fence.clamp(tgt, tgt_v)[:2]
        out = track(pos, yaw, tracked, tracked_v, params, scales, home_fence)
        rows.append(log_row(t, tgt, tgt_v, pos, vel, yaw, out))
        if output == "attitude":
            c = out.commands
            if airframe == "ardrone":  # eqs. 17-20 as the bundled AR Drone reads them: a tilt per unit command
                d = Demand(c.roll * scales.roll_angle_rad, c.pitch * scales.pitch_angle_rad,
                           c.yaw_rate * scales.yaw_rate_rad_s, c.vertical * scales.climb_speed_m_s)
            else:
                d = demand(stage.step(t, out.v_cmd_enu_m_s, vel, yaw, c.yaw_rate * scales.yaw_rate_rad_s))
            for _ in range(sub):
                state = rb.step(state, d)
            continue
        sp = out.velocity
        for j in range(sub):
            a = autopilot_loop.step(t + j * model_step_s, sp.velocity_enu_m_s, state.velocity_enu_m_s,
                                    state.yaw_enu_rad, sp.yaw_rate_enu_rad_s)
            state = rb.step(state, demand(a))
    log = np.asarray(rows)
    return SimResult(traj, params, log, metrics(log, traj.start_delay_s))


@dataclass(frozen=True)
class BatchResult:
    """N runs of one mission. t_s: (T,); target_enu_m: (T, 3);
    drone_enu_m: (N, T, 3); commands: (N, T, 4); error_m: (N, T)."""

    trajectory: Trajectory
    params: tuple[LawParams, ...]
    t_s: np.ndarray
    target_enu_m: np.ndarray
    drone_enu_m: np.ndarray
    commands: np.ndarray
    error_m: np.ndarray

    def metrics(self, i: int) -> Metrics:
        phase = self.t_s >= self.trajectory.start_delay_s
        err = self.error_m[i, phase]
        diff = self.drone_enu_m[i, phase] - self.target_enu_m[phase]
        return Metrics.of(err, np.hypot(diff[:, 0], diff[:, 1]), diff[:, 2], float(self.t_s[-1] - self.t_s[0]),
                          len(self.t_s))


def simulate_batch(
    traj: Trajectory,
    params: list[LawParams],
    scales: VehicleScales = VehicleScales(),
    control_period_s: float = 0.05,
    model_step_s: float = 0.01,
    model_params: ModelParams = ModelParams(),
) -> BatchResult:
    """Fly one mission N times at once, one LawParams per run, vectorised."""
    sub = _substeps(control_period_s, model_step_s)
    n = len(params)
    bp = BatchParams.stack(list(params))
    model = ArDroneModel(model_step_s, model_params)
    state = model.initial(n, traj.drone_start_m)
    steps = int(math.floor(traj.duration_s / control_period_s + 1e-9)) + 1
    t_s = np.arange(steps) * control_period_s
    samples = [traj.at(float(t)) for t in t_s]
    tgt = np.array([s[0] for s in samples])
    tgt_v = np.array([s[1] for s in samples])
    drone = np.empty((n, steps, 3))
    cmds = np.empty((n, steps, 4))
    for k in range(steps):
        pos = state.position_enu_m
        drone[:, k] = pos
        cmds[:, k] = track_batch(pos, state.yaw_enu_rad, tgt[k], tgt_v[k], bp, scales)
        state = model.advance(state, cmds[:, k], sub)
    err = np.linalg.norm(drone - tgt[None], axis=2)
    return BatchResult(traj, tuple(params), t_s, tgt, drone, cmds, err)
