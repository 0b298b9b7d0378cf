"""The end: after three stop setpoints, the hold mode (LOITER, AUTO.LOITER), the
land mode (LAND, AUTO.LAND, then until the vehicle disarms) or the return mode
(RTL, AUTO.RTL: the autopilot flies it home), confirmed from the HEARTBEAT; or,
armed on the ground and going nowhere, a disarm. Which one: ``--end``, or for
an envelope's verdict its own action. An end that fails (refused, never shown,
no disarm) is a warning: the flight's own reason stands."""

from __future__ import annotations

from apf_gcs.core.errors import ApfError, LinkTimeout
from apf_gcs.mavlink.dialect import mavlink

from ..commands import Transaction, TxState
from .base import Phase, Step
from .mode import mode_confirmed, request_mode


class EndMode(Step):
    """Ask for the end's mode and see it shown, within three mode timeouts and 2 s."""

    ending = True
    mode_kind = "hold"

    def enter(self, now: float) -> None:
        f = self.f
        self.mode = {"land": f.ap.land_mode, "rtl": f.ap.rtl_mode}.get(self.mode_kind, f.ap.hold_mode)
        self.detail = self.mode
        self.request = request_mode(f, self.mode)
        self.deadline_s = now + f.wall(f.cfg.mode_timeout_s * 3 + 2.0)

    def step(self, now: float) -> None:
        f = self.f
        try:
            confirmed = mode_confirmed(f, self.request, now)
        except ApfError as exc:
            return f.end_failed(exc)
        if not confirmed:
            if now >= self.deadline_s:
                f.end_failed(LinkTimeout(f"the vehicle to show {self.mode}", f.cfg.mode_timeout_s * 3))
            return
        self.shown(now)

    def shown(self, now: float) -> None:
        self.f.done()


class EndHold(EndMode):
    phase = Phase.HOLDING


class EndRtl(EndMode):
    """The autopilot's return to launch (RTL, AUTO.RTL): shown, then the autopilot flies it home and lands."""

    phase = Phase.RETURNING
    mode_kind = "rtl"


class EndLand(EndMode):
    phase = Phase.LANDING
    mode_kind = "land"

    def shown(self, now: float) -> None:
        self.f.goto(UntilDisarmed(self.f), now)


class UntilDisarmed(Step):
    """Landing: until the vehicle disarms by itself, within alt / 0.4 m/s + 30 s of vehicle time."""

    phase = Phase.LANDING
    ending = True

    def enter(self, now: float) -> None:
        self.detail = "until disarmed"
        self.limit_s = self.f.cfg.takeoff_alt_m / 0.4 + 30.0
        self.deadline_s = now + self.f.wall(self.limit_s)

    def step(self, now: float) -> None:
        if not self.f.v.armed:
            return self.f.done()
        if now >= self.deadline_s:
            self.f.end_failed(LinkTimeout("the vehicle to land and disarm", self.limit_s))


class Disarm(Step):
    """Armed on the ground and going nowhere (a refused take-off, a stop before it): disarm."""

    phase = Phase.LANDING
    ending = True

    def enter(self, now: float) -> None:
        self.detail = "disarming"
        self.tx: Transaction = self.f.ask("DISARM", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, attempts=3)

    def step(self, now: float) -> None:
        if self.f.transact(self.tx, now) is not TxState.PENDING or not self.f.v.armed:
            self.f.done()


END_PHASES: dict[str, type[EndMode]] = {"hold": EndHold, "land": EndLand, "rtl": EndRtl}
