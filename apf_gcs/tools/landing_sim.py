"""Landings on a moving pad, offline: the flight's landing (``core.landing``)
and law against the rigid-body multirotor, on a pad that drives a mission's
path and carries what touches down on it.

One run: the vehicle starts hovering at the approach height over the pad,
tracks it for ``track_s``, then lands with the live flight's landing machine
and parameters. The law sees the pad as a live feed would: sampled at
``pad_rate_hz``, ``latency_s`` late, with Gaussian noise of ``pad_noise_m`` per
axis, its velocity estimated from the samples (``flight.targets.VelocityEstimator``)
and the newest sample carried forward by its age. The wind and gusts are
apf-sim's. The deck: a vehicle on the ground within ``pad_radius_m`` of the
pad's centre moves with the pad; one that touches down off it stays.

A landing succeeds when the landing machine touched down (then the vehicle is
disarmed: the run ends) and the vehicle, in truth, touched down within the
pad's radius of its centre, at most ``max_touchdown_m_s`` fast vertically.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from apf_gcs.core.airframe import for_law
from apf_gcs.core.landing import Landing, LandingParams, Stage
from apf_gcs.core.law import LawParams, VehicleScales
from apf_gcs.core.mission import Trajectory
from apf_gcs.core.models.rigidbody import Demand, RigidBodyModel
from apf_gcs.core.models.wind import wind_step
from apf_gcs.core.preview import PreviewParams, TrackingLaw
from apf_gcs.flight.targets import VelocityEstimator

from .offline import MultirotorPilot


@dataclass(frozen=True, slots=True)
class LandingCase:
    """One offline landing's conditions (ENU, m, m/s, s)."""

    wind_m_s: float = 0.0
    wind_from_deg: float = 0.0
    gust_m_s: float = 0.0
    pad_noise_m: float = 0.0
    latency_s: float = 0.0
    pad_rate_hz: float = 20.0
    track_s: float = 20.0
    timeout_s: float = 120.0  # of the landing
    max_touchdown_m_s: float = 0.5
    seed: int = 0


@dataclass(frozen=True, slots=True)
class LandingRun:
    landed: bool  # touched down on the pad, in truth, gently enough
    result: str  # the landing machine's: landed, failed, or the stage it was left in at the timeout
    attempts: int
    error_m: float  # in truth: the vehicle's horizontal distance from the pad's centre at touchdown (nan: none)
    vertical_speed_m_s: float  # in truth, as it touched (nan: none)
    failure: str | None

    def as_dict(self) -> dict:
        """JSON-ready (no NaN: null)."""
        def num(x: float):
            return round(x, 4) if math.isfinite(x) else None
        return {"landed": self.landed, "result": self.result, "attempts": self.attempts,
                "error_m": num(self.error_m), "vertical_speed_m_s": num(self.vertical_speed_m_s),
                "failure": self.failure}


CALM, DEFAULT_LANDING, DEFAULT_LAW = LandingCase(), LandingParams(), LawParams()


def land_offline(pad: Trajectory, case: LandingCase = CALM, landing: LandingParams = DEFAULT_LANDING,
                 law: str = "preview", control_period_s: float = 0.05, model_step_s: float = 0.01,
                 law_params: LawParams = DEFAULT_LAW) -> LandingRun:
    """One landing on ``pad`` (a mission's path, its z the deck's height), flown as the module says."""
    rng = np.random.default_rng(case.seed)
    rb = RigidBodyModel(model_step_s)
    preview = PreviewParams()
    scales = VehicleScales()
    pilot = MultirotorPilot(for_law(law, preview), rb, control_period_s, scales)
    tracking = TrackingLaw(law, law_params, preview, scales, None)
    seen = VelocityEstimator(tau_s=0.3)
    p0, _ = pad.at(0.0)
    state = rb.initial((p0[0], p0[1], p0[2] + landing.approach_m))
    gust = np.zeros(3)
    machine: Landing | None = None
    sub = round(control_period_s / model_step_s)
    sample_every = max(1, round(1.0 / (case.pad_rate_hz * control_period_s)))
    contact: tuple[float, float] | None = None  # truth, as the vehicle first rested on the deck
    t, k, rx_t = 0.0, 0, 0.0
    end_s = case.track_s + case.timeout_s
    d = Demand(0.0, 0.0, 0.0, 0.0)
    while t < end_s and not (machine is not None and machine.done):
        if k % sample_every == 0:  # a feed sample, latency_s late
            p, _ = pad.at(max(0.0, t - case.latency_s))
            noisy = tuple((np.asarray(p) + rng.normal(0.0, case.pad_noise_m, 3)).tolist()) if case.pad_noise_m else p
            seen.add(t - case.latency_s, noisy)
            rx_t = t
        assert seen.p is not None
        v_pad = seen.velocity
        age = t - rx_t  # the newest sample carried forward by its age, as the live feeds are
        pad_seen = (seen.p[0] + v_pad[0] * age, seen.p[1] + v_pad[1] * age, seen.p[2] + v_pad[2] * age)
        pos, vel, yaw = state.position_enu_m, state.velocity_enu_m_s, state.yaw_enu_rad
        if t < case.track_s:
            target, target_v = (pad_seen[0], pad_seen[1], pad_seen[2] + landing.approach_m), v_pad
        else:
            machine = machine or Landing(landing)
            g = machine.step(t, pos, vel, pad_seen, v_pad)
            target, target_v = g.target_enu_m, g.target_vel_enu_m_s
        out, _ = tracking(t, pos, vel, yaw, target, target_v, None)
        d = pilot.demand(t, out, vel, yaw)
        for _ in range(sub):
            wind, gust = wind_step(gust, case.wind_m_s, case.wind_from_deg, case.gust_m_s, model_step_s, rng)
            before_vz = state.velocity_enu_m_s[2]
            state = rb.step(state, d, (0.0, 0.0, 0.0) if wind is None else tuple(wind.tolist()))
            state, contact = _deck(state, pad, t, model_step_s, landing.pad_radius_m, contact, before_vz)
        t += control_period_s
        k += 1
    if machine is None:
        return LandingRun(False, "not begun", 0, math.nan, math.nan, "the track never ended")
    s = machine.summary()
    err, vz = contact if contact is not None else (math.nan, math.nan)
    ok = (machine.stage is Stage.TOUCHDOWN and contact is not None and err <= landing.pad_radius_m
          and -vz <= case.max_touchdown_m_s)
    return LandingRun(ok, s["result"], s["attempts"], err, vz, machine.failure)


def _deck(state, pad: Trajectory, t: float, dt: float, radius_m: float, contact, before_vz: float):
    """The deck under the vehicle: one resting on it within its radius moves with it; the first rest is the
    touchdown (its truth: distance from the pad's centre, vertical speed just before)."""
    (x, y, z), (p, v) = state.position_enu_m, pad.at(t)
    if z > p[2] + 1e-9:
        return state, contact
    off = math.hypot(x - p[0], y - p[1])
    if contact is None:
        contact = (off, before_vz)
    if off > radius_m:
        return state, contact
    moved = (x + v[0] * dt, y + v[1] * dt, p[2])
    return replace(state, position_enu_m=moved, velocity_enu_m_s=(v[0], v[1], 0.0)), contact
