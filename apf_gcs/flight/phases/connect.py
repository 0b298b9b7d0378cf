"""Connect: the first HEARTBEAT of an autopilot component of the vehicle's system
pins that component and chooses the autopilot profile."""

from __future__ import annotations

from apf_gcs.core.errors import ConfigError, LinkTimeout, VehicleNotReady
from apf_gcs.mavlink.autopilots import autopilot_name, profile_for
from apf_gcs.mavlink.dialect import mavlink

from ..actions import Say, SendParamRead
from ..stream import CLIMB_PARAMS, multirotor_params
from ..ports import ADVANCE, Identified, Next
from .base import Phase, Step
from apf_gcs.core.kinds import Airframe, Output


class Identify(Step):
    """Until the vehicle's first autopilot HEARTBEAT (exit 3 after ``heartbeat_timeout_s``, wall);
    then which autopilot it is (another one is a ConfigError), and whether it may be flown from
    here (an armed vehicle is not)."""

    phase = Phase.CONNECTING

    def enter(self, now: float) -> None:
        self.deadline_s = now + self.f.cfg.heartbeat_timeout_s  # wall: there is no vehicle clock yet
        self.detail = f"a heartbeat from system {self.f.cfg.vehicle_sysid}"

    def step(self, now: float) -> Next | None:
        f = self.f
        if f.v.compid is None:
            if now >= self.deadline_s:
                raise LinkTimeout(f"a heartbeat from system {f.cfg.vehicle_sysid}", f.cfg.heartbeat_timeout_s)
            return None
        autopilot = f.v.autopilot if f.v.autopilot is not None else mavlink.MAV_AUTOPILOT_INVALID
        if f.profile is None:
            found = profile_for(autopilot)
            if found is None:
                raise ConfigError(f"system {f.cfg.vehicle_sysid} runs {autopilot_name(autopilot)}; "
                                  "apf-gcs flies ArduPilot and PX4 (force one with --autopilot)")
            f.tell(Identified(found))
        f.outbox.append(Say(f"vehicle {f.cfg.vehicle_sysid}:{f.v.compid} is {f.ap.name} "
                            f"({autopilot_name(autopilot)}), mode {f.mode_name}"))
        if f.cfg.output == Output.ATTITUDE:
            self._attitude_output()
        if f.v.armed:
            raise VehicleNotReady("the vehicle is armed already: apf-gcs arms it itself, on the ground")
        return ADVANCE

    def _attitude_output(self) -> None:
        f = self.f
        if f.cfg.airframe_for == Airframe.ARDRONE and f.ap.attitude_thrust == "collective":
            raise ConfigError(f"--airframe ardrone needs a climb-rate thrust; {f.ap.name} reads thrust as "
                              "collective thrust: fly it with --airframe multirotor or --output velocity")
        if f.cfg.airframe_for == Airframe.ARDRONE:
            how = "the paper's eqs. 17-20 (a tilt is a speed)"
        else:
            mp, tau = multirotor_params(f.cfg), f.cfg.velocity_blend_s
            blend = f", its drift from the position's rate taken out over {tau:g} s" if tau > 0 else ""
            how = (f"a velocity loop on the measured velocity (K_v {mp.k_v_1_s:g} 1/s{blend}), "
                   f"tilt <= {mp.tilt_max_deg:g} deg, {f.ap.attitude_thrust} thrust")
        f.outbox.append(Say(f"attitude output for airframe {f.cfg.airframe_for}: {how}"))
        ask_climb_params(f)


def ask_climb_params(f) -> None:
    """WPNAV_SPEED_UP/DN, which scale a climb-rate thrust: needed by the multirotor stage only."""
    if (f.cfg.output != Output.ATTITUDE or f.cfg.airframe_for != Airframe.MULTIROTOR
            or f.ap.attitude_thrust != "climb-rate"):
        return
    for name in CLIMB_PARAMS:
        if name not in f.v.params:
            f.outbox.append(SendParamRead(name))
