"""Mode: the tracking mode (GUIDED, OFFBOARD), confirmed from the HEARTBEAT, never
from the ACK, and asked again if it did not happen (three times). From then on
any other mode is someone else taking over (the coordinator's watch, exit 5)."""

from __future__ import annotations

from apf_gcs.core.errors import CommandRejected, LinkTimeout
from apf_gcs.mavlink.dialect import mavlink

from ..commands import ShownRequest, Verdict
from ..ports import ADVANCE, ModeConfirmed, Next
from .base import Phase, Step


def request_mode(f, name: str) -> ShownRequest:
    """DO_SET_MODE(name), to be shown in the HEARTBEAT within ``mode_timeout_s``."""
    wanted = f.ap.mode_number(name)

    def ask():
        return f.ask(f"DO_SET_MODE({name})", mavlink.MAV_CMD_DO_SET_MODE, *f.ap.set_mode_params(name))

    def repeated() -> None:
        f.stats["mode_requests_repeated"] += 1

    return ShownRequest(ask, lambda: f.v.mode == wanted, f.wall(f.cfg.mode_timeout_s), on_repeat=repeated)


def mode_confirmed(f, request: ShownRequest, now: float) -> bool:
    """True once the HEARTBEAT shows the mode; raises for a refusal, a silence, or a mode never shown."""
    verdict = request.poll(now, lambda tx: f.transact(tx, now))
    if verdict is Verdict.SHOWN:
        if request.tx.result is None:  # its ACK was lost, or is late: the HEARTBEAT is the confirmation
            f.stats["mode_confirmed_before_ack"] += 1
        return True
    if verdict is Verdict.REFUSED:
        raise f.refused(request.tx, now)
    if verdict is Verdict.NO_ACK:
        raise LinkTimeout(f"COMMAND_ACK of {request.tx.name}", request.tx.waited_s)
    if verdict is Verdict.NOT_SHOWN:
        raise CommandRejected(request.tx.name, "not shown in the HEARTBEAT",
                              f"still {f.mode_name} after {request.asks} accepted requests")
    return False


class SwitchMode(Step):
    phase = Phase.SWITCHING
    watches_link = True
    setup = True

    def enter(self, now: float) -> None:
        self.detail = self.f.ap.tracking_mode
        self.request = request_mode(self.f, self.f.ap.tracking_mode)

    @property
    def streams(self) -> bool:
        return self.streams_before_mode()

    def step(self, now: float) -> Next | None:
        if not mode_confirmed(self.f, self.request, now):
            return None
        assert self.f.v.mode is not None  # (shown)
        self.f.tell(ModeConfirmed(self.f.v.mode))
        return ADVANCE
