"""Commands to the vehicle: one COMMAND_LONG transaction at a time, and the rule
that a mode or the armed state counts only once the HEARTBEAT shows it.

A :class:`Transaction` is sent, waits for its COMMAND_ACK and is re-sent on a
timeout; its :class:`TxState` says where it stands. A :class:`ShownRequest`
wraps transactions for a change the vehicle must *show*: PX4 ACKs modes it
ignores, ArduCopter reverts a mode set during its boot, and an ACK can be
lost while the change happened. So the HEARTBEAT decides:

* the change shown (with the request sent): done, with or without its ACK;
* ACKed, yet not shown within ``show_timeout_s``: asked again, at most ``asks``
  times in all, then NOT_SHOWN;
* refused or unanswered: REFUSED or NO_ACK.

Each phase turns those verdicts into its own error.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable

from apf_gcs.core.errors import CommandRejected
from apf_gcs.mavlink.dialect import mavlink

from .actions import SendCommand

MAV_RESULT_NAMES = {k: v.name for k, v in mavlink.enums["MAV_RESULT"].items()}


def result_name(result: int | None) -> str:
    return MAV_RESULT_NAMES.get(result, str(result)) if result is not None else "no result"


class TxState(enum.Enum):
    PENDING = "pending"
    ACCEPTED = "accepted"
    REFUSED = "refused"
    TIMEOUT = "timeout"


class Transaction:
    """One command in flight: sent, waiting for its COMMAND_ACK, re-sent on a timeout.

    Each wait is 1.5 times the one before (at most MAX_BACKOFF times the first). It gives
    up after ``attempts`` sends, and, with ``give_up_s`` (wall), not before that moment
    either: the commands before take-off are retried until the readiness deadline, so
    that a lossy link delays the start but does not end it.
    """

    MAX_BACKOFF = 2.0  # a resend at least every two timeouts: enough sends before the deadline at 40 % loss

    def __init__(self, name: str, command: int, params: tuple[float, ...], timeout_s: float, attempts: int,
                 give_up_s: float | None = None) -> None:
        self.name, self.command, self.params = name, command, params
        self.timeout_s, self.attempts, self.give_up_s = timeout_s, attempts, give_up_s
        self.sent = 0
        self.deadline = -math.inf
        self.result: int | None = None

    def _exhausted(self, now: float) -> bool:
        return self.sent >= self.attempts and (self.give_up_s is None or now >= self.give_up_s)

    def next_send(self, now: float) -> SendCommand | None:
        """The (re)send that is due now, if any."""
        if self.result is not None or now < self.deadline or self._exhausted(now):
            return None
        self.deadline = now + self.timeout_s * min(self.MAX_BACKOFF, 1.5 ** self.sent)
        self.sent += 1
        return SendCommand(self.name, self.command, self.params, min(self.sent - 1, 255))

    def acked(self, result: int) -> None:
        if result == mavlink.MAV_RESULT_IN_PROGRESS:  # the vehicle is on it: give it another timeout
            self.deadline += self.timeout_s
            return
        self.result = result

    def state(self, now: float) -> TxState:
        if self.result is not None:
            return TxState.ACCEPTED if self.result == mavlink.MAV_RESULT_ACCEPTED else TxState.REFUSED
        if now >= self.deadline and self._exhausted(now):
            return TxState.TIMEOUT
        return TxState.PENDING

    @property
    def waited_s(self) -> float:
        return sum(self.timeout_s * min(self.MAX_BACKOFF, 1.5 ** k) for k in range(self.sent))

    def rejected(self, detail: str) -> CommandRejected:
        return CommandRejected(self.name, result_name(self.result), detail)


class Verdict(enum.Enum):
    PENDING = "pending"
    SHOWN = "shown"
    REFUSED = "refused"
    NO_ACK = "no ACK"
    NOT_SHOWN = "not shown"


class ShownRequest:
    """A command whose effect the HEARTBEAT must show (module docstring).

    ``ask()`` starts a Transaction (the caller's factory, which also puts it in flight);
    ``shown()`` says whether the HEARTBEAT shows the change; ``show_timeout_s`` is wall
    time from the ACK; ``give_up_s`` (wall) ends the asking early.
    """

    def __init__(self, ask: Callable[[], Transaction], shown: Callable[[], bool], show_timeout_s: float,
                 asks: int = 3, give_up_s: float = math.inf, on_repeat: Callable[[], None] = lambda: None) -> None:
        self._ask, self._shown, self.show_timeout_s = ask, shown, show_timeout_s
        self.max_asks, self.give_up_s, self._on_repeat = asks, give_up_s, on_repeat
        self.asks = 1
        self.tx = ask()
        self._show_by = math.inf

    def poll(self, now: float, transact: Callable[[Transaction], TxState]) -> Verdict:
        """The verdict now. The HEARTBEAT is looked at first; ``transact`` then polls the
        transaction (sending what is due) for its state."""
        if self.tx.sent > 0 and self._shown():
            return Verdict.SHOWN
        state = transact(self.tx)
        if state is TxState.REFUSED:
            return Verdict.REFUSED
        if state is TxState.TIMEOUT:
            return Verdict.NO_ACK
        if state is TxState.ACCEPTED:
            if self._show_by == math.inf:
                self._show_by = now + self.show_timeout_s
            elif now >= self._show_by:  # ACKed, yet the HEARTBEAT does not show it: ask again
                if self.asks >= self.max_asks or now >= self.give_up_s:
                    return Verdict.NOT_SHOWN
                self._on_repeat()
                self.asks += 1
                self.tx = self._ask()
                self._show_by = math.inf
        return Verdict.PENDING
