"""The end: after three stop setpoints, the hold mode (LOITER, AUTO.LOITER), the
land mode (LAND, AUTO.LAND, then until the vehicle disarms) or the return mode
(RTL, AUTO.RTL: the autopilot flies it home), confirmed from the HEARTBEAT; or,
armed on the ground and going nowhere, a disarm. Which one: ``--end``, or for
an envelope's verdict its own action. An end that fails (refused, never shown,
no disarm) is a warning: the flight's own reason stands."""

from __future__ import annotations

from apf_gcs.core.errors import ApfError, LinkTimeout
from apf_gcs.core.kinds import EndAction
from apf_gcs.mavlink.dialect import mavlink

from ..commands import Transaction, TxState
from ..ports import ENDED, EndFailed, Enter, Next
from .base import Phase, Step
from .mode import mode_confirmed, request_mode


class EndMode(Step):
    """Ask for the end's mode and see it shown, within three mode timeouts and 2 s."""

    ending = True

    def end_mode(self) -> str:
        """The autopilot's mode this end asks for (by its profile's name for it)."""
        return self.f.ap.hold_mode

    def enter(self, now: float) -> None:
        f = self.f
        self.mode = self.end_mode()
        self.detail = self.mode
        self.request = request_mode(f, self.mode)
        self.deadline_s = now + f.wall(f.cfg.mode_timeout_s * 3 + 2.0)

    def step(self, now: float) -> Next | None:
        f = self.f
        try:
            confirmed = mode_confirmed(f, self.request, now)
        except ApfError as exc:
            return EndFailed(exc)
        if not confirmed:
            if now >= self.deadline_s:
                return EndFailed(LinkTimeout(f"the vehicle to show {self.mode}", f.cfg.mode_timeout_s * 3))
            return None
        return self.shown()

    def shown(self) -> Next:
        """Where the end goes once its mode is shown: done (a hold, a return), or on to the disarm (a landing)."""
        return ENDED


class EndHold(EndMode):
    phase = Phase.HOLDING


class EndRtl(EndMode):
    """The autopilot's return to launch (RTL, AUTO.RTL): shown, then the autopilot flies it home and lands."""

    phase = Phase.RETURNING

    def end_mode(self) -> str:
        return self.f.ap.rtl_mode


class EndLand(EndMode):
    phase = Phase.LANDING

    def end_mode(self) -> str:
        return self.f.ap.land_mode

    def shown(self) -> Next:
        return Enter(UntilDisarmed(self.f))


class UntilDisarmed(Step):
    """Landing: until the vehicle disarms by itself, within alt / 0.4 m/s + 30 s of vehicle time."""

    phase = Phase.LANDING
    ending = True

    def enter(self, now: float) -> None:
        self.detail = "until disarmed"
        self.limit_s = self.f.cfg.takeoff_alt_m / 0.4 + 30.0
        self.deadline_s = now + self.f.wall(self.limit_s)

    def step(self, now: float) -> Next | None:
        if not self.f.v.armed:
            return ENDED
        if now >= self.deadline_s:
            return EndFailed(LinkTimeout("the vehicle to land and disarm", self.limit_s))
        return None


class Disarm(Step):
    """Armed on the ground and going nowhere (a refused take-off, a stop before it): disarm."""

    phase = Phase.LANDING
    ending = True

    def enter(self, now: float) -> None:
        self.detail = "disarming"
        self.tx: Transaction = self.f.ask("DISARM", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, attempts=3)

    def step(self, now: float) -> Next | None:
        if self.f.transact(self.tx, now) is not TxState.PENDING or not self.f.v.armed:
            return ENDED
        return None


END_PHASES: dict[str, type[Step]] = {EndAction.HOLD: EndHold, EndAction.LAND: EndLand, EndAction.RTL: EndRtl}
"""The end's phase of each end action that is an autopilot's mode (``core.kinds.MODE_ENDS``; a landing on the
target is its own phase of the plan, flown before the end)."""
