"""The offline closed loop: the law against the AR Drone model (or a rigid-body
multirotor), no MAVLink.

Deterministic: a fixed model step, the law evaluated every control period
with the commands held in between (a zero-order hold, as a real controller
does), the target sampled from the mission at the same instants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from apf_gcs.core.models import onboard as autopilot
from apf_gcs.core.models.ardrone import PSI, ArDroneModel, ModelParams
from apf_gcs.core.models.wind import wind_step

from apf_gcs.core import frames
from apf_gcs.core.argtypes import require_non_negative
from apf_gcs.core.airframe import MultirotorParams, for_law
from apf_gcs.core.fence import Fence
from apf_gcs.core.frames import Vec3
from apf_gcs.core.law import BatchParams, LawOutput, LawParams, VehicleScales, track_batch
from apf_gcs.core.learned import Policy, SafetyNet
from apf_gcs.core.metrics import Metrics, log_row, metrics
from apf_gcs.core.mission import Trajectory
from apf_gcs.core.obstacles import AvoidParams, ObstacleField, avoid_params_for
from apf_gcs.core.preview import PreviewParams, TrackingLaw
from apf_gcs.flight.targets import VelocityEstimator
from apf_gcs.core.kinds import Airframe, Output


@dataclass(frozen=True)
class SimResult:
    trajectory: Trajectory
    params: LawParams
    log: np.ndarray  # (steps, len(LOG_COLUMNS))
    metrics: Metrics
    tilt_flu_rad: np.ndarray | None = None  # (steps, 2): the vehicle's (roll_left, pitch_forward) at each row
    net: dict | None = None  # a learned policy's flight: who flew how many periods, the net's takeovers


def _substeps(control_period_s: float, model_step_s: float) -> int:
    if not (math.isfinite(control_period_s) and control_period_s > 0):
        raise ValueError(f"control period must be a finite number > 0 s, got {control_period_s!r}")
    n = round(control_period_s / model_step_s)
    if n < 1 or abs(n * model_step_s - control_period_s) > 1e-9:
        raise ValueError(
            f"control period {control_period_s:g} s must be a whole multiple of the model step {model_step_s:g} s")
    return n


@dataclass(frozen=True, slots=True)
class Disturbances:
    """What the robustness runs add (all off by default).

    wind_m_s, wind_from_deg: a steady wind, blowing from this compass direction (clockwise from north).
    gust_m_s: gusts, the std of a first-order Gauss-Markov process of time constant 2 s (as apf-sim's
        SIM_WIND_GUST), horizontal (a third of it vertical).
    target_noise_m: the target is measured (an LPS feed): its position carries Gaussian noise of this std
        per axis, and its velocity is estimated from the noisy samples, as the live feeds do; the
        preview law then has no look-ahead (past samples only).
    telemetry_loss: the fraction of control periods whose telemetry is lost: the law is not
        evaluated and the last command is held (as a live flight waits for the next position).
    seed: of the noise, gust and loss generators.
    """

    wind_m_s: float = 0.0
    wind_from_deg: float = 0.0
    gust_m_s: float = 0.0
    target_noise_m: float = 0.0
    telemetry_loss: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        require_non_negative(self, ("wind_m_s", "wind_from_deg", "gust_m_s", "target_noise_m", "telemetry_loss"))
        if self.telemetry_loss >= 1.0:
            raise ValueError(f"telemetry_loss must be below 1, got {self.telemetry_loss!r}")


NO_DISTURBANCES = Disturbances()


class _Wind:
    """The wind of ``Disturbances`` at each model step, ENU m/s (None: calm), as apf-sim steps it."""

    def __init__(self, d: Disturbances, dt_s: float, rng: np.random.Generator) -> None:
        self.d, self.dt_s, self.rng = d, dt_s, rng
        self.gust = np.zeros(3)
        self.on = d.wind_m_s > 0 or d.gust_m_s > 0

    def step(self) -> np.ndarray | None:
        wind, self.gust = wind_step(self.gust, self.d.wind_m_s, self.d.wind_from_deg, self.d.gust_m_s, self.dt_s,
                                    self.rng)
        return wind


class _Tracker:
    """The law of one offline run, either of them: what it sees of the target (the mission, or a
    noisy measurement of it), one evaluation per control period, and which periods are lost."""

    def __init__(self, traj: Trajectory, params: LawParams, scales: VehicleScales, law: str,
                 preview: PreviewParams, fence: Fence | None, d: Disturbances, rng: np.random.Generator,
                 avoid: AvoidParams | None = None, policy: Policy | None = None) -> None:
        self.traj, self.params, self.scales, self.d, self.rng = traj, params, scales, d, rng
        home_fence = fence.at(traj.drone_start_m[0], traj.drone_start_m[1]) if fence is not None else None
        field = ObstacleField(traj.obstacles, avoid) if traj.obstacles and avoid is not None else None
        self.net = SafetyNet(policy) if policy is not None else None
        self.law = TrackingLaw(law, params, preview, scales, home_fence, field, self.net)
        self.measured = VelocityEstimator() if d.target_noise_m > 0 else None

    def net_summary(self) -> dict | None:
        return self.net.summary() if self.net is not None else None

    def lost(self, k: int) -> bool:
        """Is control period k's telemetry lost (never the first)?"""
        return k > 0 and self.d.telemetry_loss > 0 and self.rng.random() < self.d.telemetry_loss

    def _seen(self, t: float, tgt: Vec3, tgt_v: Vec3) -> tuple[Vec3, Vec3]:
        """The target as the law sees it: exact, or measured with noise (velocity estimated)."""
        if self.measured is None:
            return tgt, tgt_v
        noisy = tuple((np.asarray(tgt) + self.rng.normal(scale=self.d.target_noise_m, size=3)).tolist())
        self.measured.add(t, noisy)
        return self.measured.p or noisy, self.measured.velocity

    def __call__(self, t: float, pos: Vec3, vel: Vec3, yaw: float) -> tuple[LawOutput, Vec3, Vec3]:
        tgt, tgt_v = self.traj.at(t)
        seen_p, seen_v = self._seen(t, tgt, tgt_v)
        known = (lambda dt: self.traj.at(t + dt)) if self.measured is None else None  # a measured target: no future
        out, _ = self.law(t, pos, vel, yaw, seen_p, seen_v, known)
        return out, tgt, tgt_v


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
    law: str = "paper",
    preview: PreviewParams = PreviewParams(),
    multirotor: MultirotorParams | None = None,
    disturbances: Disturbances = NO_DISTURBANCES,
    avoid: AvoidParams | None = None,
    ignore_obstacles: bool = False,
    policy: Policy | None = None,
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
    law: "paper" (eqs. 11-20) or "preview" (``preview.py``); multirotor: the multirotor stage's
    parameters (None: the defaults, with the law's own K_v); disturbances: wind, target noise and
    telemetry loss (robustness runs); avoid: the obstacles' field and filter (None: the model's own,
    ``obstacles.avoid_params_for``); ignore_obstacles: fly as if the mission had none (a comparison);
    policy: a learned policy flies, ``law`` its teacher behind its net (``core.learned``).
    """
    if output not in ("attitude", "velocity"):
        raise ValueError(f"output must be 'attitude' or 'velocity', got {output!r}")
    rng = np.random.default_rng(disturbances.seed)
    if ignore_obstacles:
        traj = replace(traj, obstacles=())
    avoid = avoid or avoid_params_for("multirotor" if model == "rigid-body" else "ardrone", traj.avoidance)
    tracker = _Tracker(traj, params, scales, law, preview, fence, disturbances, rng, avoid, policy)
    wind = _Wind(disturbances, model_step_s, rng)
    if model == "rigid-body":
        return _simulate_rigid_body(traj, tracker, control_period_s, model_step_s, output,
                                    Airframe.MULTIROTOR if airframe == Airframe.AUTO else airframe,
                                    multirotor or for_law(law, preview), wind)
    if model != "ardrone":
        raise ValueError(f"model must be 'ardrone' or 'rigid-body', got {model!r}")
    if airframe == Airframe.MULTIROTOR:
        raise ValueError("the multirotor stage flies the rigid-body model (--model rigid-body); the AR Drone "
                         "model takes the paper's commands")
    sub = _substeps(control_period_s, model_step_s)
    drone = ArDroneModel(model_step_s, model_params)
    state = drone.initial(1, traj.drone_start_m)
    steps = int(math.floor(traj.duration_s / control_period_s + 1e-9)) + 1
    rows, tilts = [], []
    cmd = np.zeros((1, 4))
    sp = None
    integral = autopilot.NO_INTEGRAL  # of the onboard velocity loop (velocity output)
    for k in range(steps):
        t = k * control_period_s
        pos = tuple(state.position_enu_m[0].tolist())
        vel = tuple(state.velocity_enu_m_s[0].tolist())
        yaw = float(state.lin[0, 6])
        if not tracker.lost(k):  # a lost period holds the last command
            out, tgt, tgt_v = tracker(t, pos, vel, yaw)
            rows.append(log_row(t, tgt, tgt_v, pos, vel, yaw, out))
            pitch, roll = drone.pitch_roll_flu_rad(state)
            tilts.append((float(roll[0]), float(pitch[0])))
            cmd[0] = out.commands.as_tuple()
            sp = out.velocity
        if output == Output.ATTITUDE:
            if not wind.on:
                state = drone.advance(state, cmd, sub)
                continue
            for _ in range(sub):
                state = drone.step(state, cmd, wind.step())
            continue
        assert sp is not None
        for _ in range(sub):
            ground = (float(state.vxy_enu_m_s[0, 0]), float(state.vxy_enu_m_s[0, 1]))
            cmd[0], integral = autopilot.velocity_commands(sp.velocity_enu_m_s, sp.yaw_rate_enu_rad_s,
                                                           float(state.lin[0, PSI]), ground, integral, model_step_s)
            state = drone.step(state, cmd, wind.step())
    log = np.asarray(rows)
    return SimResult(traj, params, log, metrics(log, traj.start_delay_s), np.asarray(tilts), tracker.net_summary())


def rigid_demand(sp, climb_m_s: float):
    """An attitude setpoint (MAVLink's signs) as the rigid body's demand, its thrust read as ArduPilot
    reads it: a climb-rate demand, 0.5 for none, 0 and 1 for ``climb_m_s`` down and up."""
    from apf_gcs.core.models.rigidbody import Demand

    roll_left, pitch_fwd = frames.tilt_mavlink_to_flu(sp.roll_rad, sp.pitch_rad)
    return Demand(roll_left, pitch_fwd, frames.yaw_rate_ned_to_enu(sp.yaw_rate_rad_s),
                  (sp.thrust - 0.5) / 0.5 * climb_m_s)


class MultirotorPilot:
    """The law's output flown as the live attitude output flies it: through the multirotor stage, to the rigid
    body's demand. Every offline loop of the rigid body has one (a run's vehicle, a formation's vehicles, a
    landing's), so each flies the stage that the real vehicles fly."""

    def __init__(self, multirotor: MultirotorParams, body, control_period_s: float, scales: VehicleScales) -> None:
        from apf_gcs.core.airframe import MultirotorStage

        self.climb_m_s, self.scales = body.p.climb_max_m_s, scales  # (the body's own climb: ArduPilot's reading)
        self.params = replace(multirotor, climb_up_m_s=self.climb_m_s, climb_down_m_s=self.climb_m_s)
        self.stage = MultirotorStage(self.params, "climb-rate", control_period_s)

    def demand(self, t: float, out: LawOutput, vel: Vec3, yaw: float):
        """Period ``t``'s demand, from the law's output and the vehicle's velocity and yaw (ENU)."""
        sp = self.stage.step(t, out.v_cmd_enu_m_s, vel, yaw, out.commands.yaw_rate * self.scales.yaw_rate_rad_s,
                             out.accel_ff_enu_m_s2)
        return rigid_demand(sp, self.climb_m_s)


def _simulate_rigid_body(traj: Trajectory, tracker: _Tracker, control_period_s: float, model_step_s: float,
                         output: str, airframe: str, multirotor: MultirotorParams, wind: _Wind) -> SimResult:
    """The same loop against the rigid-body multirotor. Attitude output: the law's V_C through the
    multirotor stage, its thrust read as ArduPilot reads it (a climb-rate demand). Velocity output: the
    law's velocity setpoint through an autopilot's velocity loop (the same stage without feed-forward,
    at every model step)."""
    from apf_gcs.core.models.rigidbody import Demand, RigidBodyModel

    from apf_gcs.core.airframe import MultirotorStage

    sub = _substeps(control_period_s, model_step_s)
    rb = RigidBodyModel(model_step_s)
    scales = tracker.scales
    pilot = MultirotorPilot(multirotor, rb, control_period_s, scales)
    climb = pilot.climb_m_s
    autopilot_loop = MultirotorStage(replace(pilot.params, feed_forward=False), "climb-rate", model_step_s)
    state = rb.initial(traj.drone_start_m)
    steps = int(math.floor(traj.duration_s / control_period_s + 1e-9)) + 1
    rows, tilts = [], []
    no_wind = (0.0, 0.0, 0.0)

    def demand(sp) -> Demand:
        return rigid_demand(sp, climb)

    def advance(state, d: Demand):
        w = wind.step()
        return rb.step(state, d, no_wind if w is None else tuple(w.tolist()))

    d, sp = None, None
    for k in range(steps):
        t = k * control_period_s
        pos, vel, yaw = state.position_enu_m, state.velocity_enu_m_s, state.yaw_enu_rad
        if not tracker.lost(k):  # a lost period holds the last demand
            out, tgt, tgt_v = tracker(t, pos, vel, yaw)
            rows.append(log_row(t, tgt, tgt_v, pos, vel, yaw, out))
            tilts.append(state.tilt_flu_rad)
            c, sp = out.commands, out.velocity
            if airframe == Airframe.ARDRONE:  # eqs. 17-20 as the bundled AR Drone reads them: a tilt per unit command
                d = Demand(c.roll * scales.roll_angle_rad, c.pitch * scales.pitch_angle_rad,
                           c.yaw_rate * scales.yaw_rate_rad_s, c.vertical * scales.climb_speed_m_s)
            else:
                d = pilot.demand(t, out, vel, yaw)
        assert d is not None and sp is not None
        if output == Output.ATTITUDE:
            for _ in range(sub):
                state = advance(state, d)
            continue
        for j in range(sub):
            a = autopilot_loop.step(t + j * model_step_s, sp.velocity_enu_m_s, state.velocity_enu_m_s,
                                    state.yaw_enu_rad, sp.yaw_rate_enu_rad_s)
            state = advance(state, demand(a))
    log = np.asarray(rows)
    return SimResult(traj, tracker.params, log, metrics(log, traj.start_delay_s), np.asarray(tilts),
                     tracker.net_summary())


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


def simulate_options(traj: Trajectory, opts) -> SimResult:
    """``simulate`` with a command's options (``tools.config.SimulateOptions``); a bad combination is a
    one-line ConfigError."""
    from apf_gcs.core.errors import ConfigError

    law, name = opts.law, opts.law.name()
    try:
        return simulate(traj, law.params(), law.scales(), opts.control_period_s, opts.model_step_s,
                        output=opts.output or "attitude", fence=opts.fence.fence(), model=opts.model,
                        airframe=opts.airframe, law=name, preview=opts.stage.preview(law, name),
                        multirotor=opts.stage.multirotor(name), disturbances=opts.disturbances.disturbances(),
                        ignore_obstacles=getattr(opts, "ignore_obstacles", False), policy=law.policy())
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
