"""Failsafes: attitude output only goes out to an autopilot whose own fallback catches a stalled stream
quickly.

A held attitude is an acceleration on a multirotor: if this process stalls (a busy CPU, a blocked write),
the vehicle keeps its last tilt until the autopilot's setpoint timeout (ArduPilot's GUID_TIMEOUT, which then
levels it; PX4's COM_OF_LOSS_T, which then fails safe to a hold). ArduCopter's default of 3 s at a 20 degree
tilt is 10 m/s gained. So before anything else the timeout is read. At most ``cfg.failsafe_bound_s`` (0.5 s
by default: of vehicle time where the timeout only levels the vehicle, ArduCopter's; where it is a failsafe,
PX4's, N times that at a speed-up N, the same wall time, as PX4's own start-up scripts scale COM_OF_LOSS_T),
it is flown. Above it, ``--set-failsafe-params`` sets it to the bound (confirmed by the
PARAM_VALUE that answers the PARAM_SET); without that flag the flight is refused (exit 4) with a line that
names the parameter and its value. Velocity output needs none of this: a held velocity is a velocity."""

from __future__ import annotations

from apf_gcs.core.errors import VehicleNotReady

from ..actions import Say, SendParamRead, SendParamSet
from ..ports import ADVANCE, Next
from .base import Phase, Step
from apf_gcs.core.kinds import Output

READ_S = 10.0  # vehicle seconds to read (and to set) the timeout before giving up
READ_WALL_S = 10.0  # and never less than this of wall time (a lossy link, a loaded machine at a high speed-up:
# 3 s was too short once for the loopback flight through 20 % loss each way beside a busy suite)


class Failsafes(Step):
    phase = Phase.CONFIGURING
    setup = True

    @classmethod
    def applies(cls, flight) -> bool:
        return flight.cfg.output == Output.ATTITUDE

    def enter(self, now: float) -> None:
        f = self.f
        self.name = f.ap.setpoint_timeout_param
        self.detail = f"{self.name} (attitude output's failsafe)"
        self.deadline_s = now + max(f.wall(READ_S), READ_WALL_S)
        self.next_send_s = now
        self.asked_to_set = False

    def step(self, now: float) -> Next | None:
        f, name = self.f, self.name
        bound = f.cfg.failsafe_bound_s(f.ap.setpoint_timeout_fails_safe)
        value = f.ap.setpoint_timeout_s(f.v.params)
        if value is not None and value <= bound + 1e-6:
            if self.asked_to_set:
                f.outbox.append(Say(f"{name} set to {value:g} s (it was more than {bound:g} s)"))
            return ADVANCE
        if value is not None and not f.cfg.set_failsafe_params:
            raise VehicleNotReady(f"attitude output needs {name} at most {bound:g} s, so that a stalled setpoint "
                                  f"stream leaves the vehicle tilted no longer; it is {value:g} s: set it, or give "
                                  "--set-failsafe-params (or fly --output velocity)")
        if now >= self.deadline_s:
            what = "set" if self.asked_to_set else "read"
            raise VehicleNotReady(f"could not {what} {name}: attitude output is flown only on a known setpoint "
                                  "timeout (--output velocity needs none)")
        if now >= self.next_send_s:
            self.next_send_s = now + f.wall(1.0)
            if value is None:
                f.outbox.append(SendParamRead(name))
            else:
                self.asked_to_set = True
                f.outbox.append(SendParamSet(name, bound))
        return None
