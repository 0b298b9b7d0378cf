"""Arm, in the confirmed mode only. A refusal that the vehicle's STATUSTEXT calls
temporary ("Need Position Estimate", "waiting for ...") is retried every 2 s of
vehicle time until the readiness deadline; any other is fatal (exit 4, with the
vehicle's words). An ARM that is ACKed but not shown armed in the HEARTBEAT is
asked again, three times in all, within the readiness deadline."""

from __future__ import annotations

import math

from apf_gcs.core.errors import LinkTimeout
from apf_gcs.mavlink.autopilots import is_temporary
from apf_gcs.mavlink.dialect import mavlink

from ..commands import ShownRequest, Verdict
from ..ports import ADVANCE, Answered, Armed, Next
from .base import Phase, Step


class Arm(Step):
    phase = Phase.ARMING
    watches_link = True
    setup = True
    armed_matters = True

    def enter(self, now: float) -> None:
        self.request: ShownRequest | None = None
        self.retry_s = -math.inf

    @property
    def streams(self) -> bool:
        return self.streams_before_mode()

    def step(self, now: float) -> Next | None:
        f = self.f
        if f.v.armed:
            f.tell(Armed())
            return ADVANCE
        if self.request is None:
            if now < self.retry_s:
                return None
            self.request = ShownRequest(lambda: f.ask("ARM", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1),
                                        lambda: f.v.armed, f.wall(f.cfg.mode_timeout_s),
                                        give_up_s=f.ready_deadline_s, on_repeat=self._repeated)
        tx = self.request.tx
        verdict = self.request.poll(now, lambda t: f.transact(t, now))
        if verdict is Verdict.NO_ACK:
            raise LinkTimeout("COMMAND_ACK of ARM", tx.waited_s)
        if verdict is Verdict.NOT_SHOWN:
            raise LinkTimeout("the vehicle to report armed", self.request.asks * f.cfg.mode_timeout_s)
        if verdict is Verdict.REFUSED:
            text = f.recent_text(now)
            if not text and now < tx.deadline:
                return None  # the STATUSTEXT that explains a refusal may follow its ACK: give it a moment
            if is_temporary(text) and now < f.ready_deadline_s:
                f.stats["arm_retries"] += 1
                self.detail = f"retrying: {text}"
                self.request = None
                f.tell(Answered())
                self.retry_s = now + f.wall(2.0)
                return None
            raise f.refused(tx, now)
        return None

    def _repeated(self) -> None:
        self.f.stats["arm_requests_repeated"] += 1
