"""Configure: telemetry rates (MAV_CMD_SET_MESSAGE_INTERVAL), the home position and
the autopilot's version. All optional: a refusal or a silence is a warning. Except
one silence: a vehicle that signs its frames (MAVLink 2 signing), to an apf-gcs
without the key, that answers none of its commands, ignores unsigned ones (ArduPilot
does on every link but SERIAL0): that is a VehicleNotReady naming --signing-key,
at the first request's end, not a flight that fails later on a parameter."""

from __future__ import annotations

from apf_gcs.core.errors import VehicleNotReady
from apf_gcs.mavlink.dialect import mavlink

from ..actions import Say, SendCommand, SendParamRead
from ..commands import Transaction, TxState, result_name
from ..ports import ADVANCE, Answered, Next
from .base import Phase, Step
from .connect import ask_climb_params


RESET_HZ = 5.0  # the estimator's reset counter (PX4's ODOMETRY): a reset is braked on within 0.2 s


class Configure(Step):
    """Each request in turn, three sends each; then on to readiness."""

    phase = Phase.CONFIGURING

    def enter(self, now: float) -> None:
        f = self.f
        rate = f.cfg.rate_hz
        rates = [("LOCAL_POSITION_NED", rate), ("ATTITUDE", rate), ("EXTENDED_SYS_STATE", 2.0), ("SYS_STATUS", 2.0),
                 ("HEARTBEAT", 1.0), (f.ap.estimator_message, 1.0)]
        if f.ap.reset_message is not None:
            rates.append((f.ap.reset_message, RESET_HZ))
        self.queue: list[tuple[str, int, tuple[float, ...]]] = [
            (f"SET_MESSAGE_INTERVAL({name})", mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
             (getattr(mavlink, f"MAVLINK_MSG_ID_{name}"), 1e6 / hz)) for name, hz in rates]
        self.queue.append(("REQUEST_MESSAGE(HOME_POSITION)", mavlink.MAV_CMD_REQUEST_MESSAGE,
                           (mavlink.MAVLINK_MSG_ID_HOME_POSITION,)))
        ask_version(f)
        ask_envelope_params(f)
        f.tell(Answered())
        self.tx: Transaction | None = None
        self.answered = False  # has the vehicle answered any request

    def step(self, now: float) -> Next | None:
        f = self.f
        while True:
            if self.tx is None:
                if not self.queue:
                    ask_version(f)  # once more, in case the first was lost
                    ask_climb_params(f)
                    return ADVANCE
                name, cmd, params = self.queue.pop(0)
                self.tx = f.ask(name, cmd, *params, attempts=3)
            state = f.transact(self.tx, now)
            if state is TxState.PENDING:
                return None
            self.answered |= state is not TxState.TIMEOUT
            if state is TxState.TIMEOUT and not self.answered:
                self._unsigned_and_ignored(self.tx.name)
            if state is not TxState.ACCEPTED:
                what = result_name(self.tx.result) if state is TxState.REFUSED else "no answer"
                f.stats["optional_requests_failed"] += 1
                f.outbox.append(Say(f"warning: {self.tx.name}: {what}; going on", True))
            self.tx = None

    def _unsigned_and_ignored(self, request: str) -> None:
        hb = self.f.v.heartbeat
        if hb is not None and hb.signed and not self.f.cfg.signed:
            raise VehicleNotReady(f"the vehicle signs its MAVLink (MAVLink 2 signing) and answered no unsigned "
                                  f"command ({request}): give its key with --signing-key")


def ask_envelope_params(f) -> None:
    """The autopilot's own fence, speed limit and navigation limits, for the envelope's warnings and the
    flight's speed limit: asked without waiting (flight/guard.py and flight/stream.py read the answers when
    they come)."""
    ap = f.ap
    names = dict.fromkeys((*ap.fence_params, *([ap.speed_param] if ap.speed_param else []), *ap.limit_params,
                           ap.setpoint_timeout_param))
    for name in names:
        if name not in f.v.params:
            f.outbox.append(SendParamRead(name))


def ask_version(f) -> None:
    """AUTOPILOT_VERSION, for the summary: asked without waiting for its ACK (nothing depends on it)."""
    if f.v.version is None:
        p = (float(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION),) + (0.0,) * 6
        f.outbox.append(SendCommand("REQUEST_MESSAGE(AUTOPILOT_VERSION)", mavlink.MAV_CMD_REQUEST_MESSAGE, p, 0))
