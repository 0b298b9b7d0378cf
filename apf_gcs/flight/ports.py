"""The ports between the flight machine (``flight.machine.Flight``) and its parts.

A phase (``phases/``) and the envelope (``guard.py``, ``estimate_watch.py``)
see the flight through :class:`FlightView`: the vehicle's state, the config,
the clock, the parts they use (the setpoint stream, the target), every member
read-only. What they decide goes back as values the machine alone applies:

* **facts** (:data:`Fact`), told with ``flight.tell(fact)`` as they are found:
  the autopilot is identified, the vehicle is airborne, the mode is confirmed,
  tracking began...;
* **transitions** (:data:`Next`), *returned* by a phase's ``step``,
  ``setpoint`` or ``disarmed``: on to the next phase of the plan, into a given
  phase, end the flight, or the end is over. A phase that raises an
  :class:`~apf_gcs.core.errors.ApfError` ends the flight with it.

The envelope alone may end a flight outright (:class:`EnvelopeView`: finish,
a takeover). Nothing here imports the machine, so the parts and the machine
import each other in one direction only: the machine imports them.
"""

from __future__ import annotations

import enum
from collections import Counter
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    from apf_gcs.core.errors import ApfError, CommandRejected
    from apf_gcs.core.estimate import FeedDelay, PoseAgreement
    from apf_gcs.core.fence import Fence
    from apf_gcs.core.landing import Landing
    from apf_gcs.core.law import LawOutput
    from apf_gcs.mavlink.autopilots import Profile

    from .actions import Action
    from .commands import Transaction, TxState
    from .config import FlightConfig
    from .schedule import Schedule
    from .stream import SetpointStream
    from .targets import FeedTarget, TargetSource
    from .vehicle import VehicleState


class Phase(enum.Enum):
    """Where a flight is, as the status line and the summary name it."""

    CONNECTING = "connecting"
    CONFIGURING = "asking for telemetry"
    READYING = "getting ready"
    PRESTREAMING = "streaming setpoints"
    SWITCHING = "switching mode"
    ARMING = "arming"
    TAKING_OFF = "taking off"
    TRACKING = "tracking"
    HOLDING = "holding"
    RETURNING = "returning"
    LANDING = "landing"
    LANDING_ON_TARGET = "landing on the target"
    DONE = "done"


# --- transitions: what a phase returns ------------------------------------------------------
@dataclass(frozen=True)
class Advance:
    """On to the next phase of the plan that applies (past the last: the mission is complete)."""


@dataclass(frozen=True)
class Enter:
    """Into this phase (a re-arm after an auto-disarm; the land mode's wait for the disarm)."""

    step: StepView


@dataclass(frozen=True)
class Finish:
    """End the flight with this reason and error (None: a success): stop, then the end's phase."""

    reason: str
    error: ApfError | None


@dataclass(frozen=True)
class Ended:
    """The end's phase is over: the flight is done, with the verdict it has."""


@dataclass(frozen=True)
class EndFailed:
    """The end's action failed (refused, never shown, no disarm): a warning, and the flight is done."""

    error: ApfError


Next = Advance | Enter | Finish | Ended | EndFailed
ADVANCE, ENDED = Advance(), Ended()


# --- facts: what a phase tells ----------------------------------------------------------------
@dataclass(frozen=True)
class Identified:
    """The autopilot is known (its first HEARTBEAT): its profile."""

    profile: Profile


@dataclass(frozen=True)
class Answered:
    """The command in flight is settled: an ACK of it from now on is a stray."""


@dataclass(frozen=True)
class ReadyBy:
    """The readiness deadline (wall): the setup's commands are retried until then."""

    deadline_s: float


@dataclass(frozen=True)
class HomeAt:
    """The take-off point (ENU): home, and the fence's centre."""

    x_m: float
    y_m: float


@dataclass(frozen=True)
class Airborne:
    """The vehicle is climbing on its own take-off (or, on PX4, on our setpoints)."""


@dataclass(frozen=True)
class Grounded:
    """The vehicle is down again (disarmed on the ground, or after a touchdown)."""


@dataclass(frozen=True)
class Armed:
    """The HEARTBEAT shows the vehicle armed: from now on a disarm is someone's doing."""


@dataclass(frozen=True)
class ModeConfirmed:
    """The mode asked for is shown: any other from now on is a takeover."""

    mode: int


@dataclass(frozen=True)
class TrackEntered:
    """The track (or a landing on the target) begins: the stream, the schedule, the envelope start over."""


@dataclass(frozen=True)
class TrackStarts:
    """The first setpoint of the track: the mission's time 0, at this vehicle time."""

    t_ms: int


@dataclass(frozen=True)
class LandingBegun:
    """A landing on the target begins: the summary reports this one."""

    landing: Landing


@dataclass(frozen=True)
class FenceIs:
    """The fence the law and the envelope hold to from now on (the landing opens its floor over the pad)."""

    fence: Fence


@dataclass(frozen=True)
class Verdict:
    """The end's verdict, decided by the phase that knows it (a landing: touched down, or aborted)."""

    reason: str
    error: ApfError | None


Fact = (Identified | Answered | ReadyBy | HomeAt | Airborne | Grounded | Armed | ModeConfirmed | TrackEntered
        | TrackStarts | LandingBegun | FenceIs | Verdict)


# --- what a part sees -------------------------------------------------------------------------
class StepView(Protocol):
    """A phase, as the machine runs it (``phases.base.Step`` is the base to subclass)."""

    @property
    def phase(self) -> Phase: ...

    @property
    def detail(self) -> str: ...

    @property
    def watches_link(self) -> bool: ...

    @property
    def setup(self) -> bool: ...

    @property
    def ending(self) -> bool: ...

    @property
    def armed_matters(self) -> bool: ...

    @property
    def guarded(self) -> bool: ...

    @property
    def streams(self) -> bool: ...

    def enter(self, now: float) -> None: ...

    def step(self, now: float) -> Next | None: ...

    def setpoint(self, t_ms: int, now: float) -> Next | None: ...

    def disarmed(self, now: float) -> Next | None: ...


class EstimateView(Protocol):
    """Of the estimate's watch, what the phases read: the pose's agreement and its delay (``--vehicle-pose``)."""

    @property
    def agreement(self) -> PoseAgreement | None: ...

    @property
    def delay(self) -> FeedDelay | None: ...


class GuardView(Protocol):
    """Of the envelope, what the phases use: it starts with the track and judges each law evaluation."""

    @property
    def estimate(self) -> EstimateView: ...

    def on_law(self, t_s: float, out: LawOutput, target_enu_m, target_vel_enu_m_s, now: float) -> None: ...

    def target_lost(self) -> None: ...


class FlightView(Protocol):
    """What a phase may read of its flight, the services it may use, and ``tell``."""

    @property
    def cfg(self) -> FlightConfig: ...

    @property
    def v(self) -> VehicleState: ...

    @property
    def stats(self) -> Counter[str]: ...

    @property
    def outbox(self) -> list[Action]: ...

    @property
    def profile(self) -> Profile | None: ...

    @property
    def ap(self) -> Profile: ...

    @property
    def stream(self) -> SetpointStream: ...

    @property
    def schedule(self) -> Schedule: ...

    @property
    def target(self) -> TargetSource: ...

    @property
    def pad(self) -> TargetSource: ...

    @property
    def pose(self) -> FeedTarget | None: ...

    @property
    def guard(self) -> GuardView: ...

    @property
    def current(self) -> StepView: ...

    @property
    def fence(self) -> Fence | None: ...

    @property
    def home_xy_m(self) -> tuple[float, float] | None: ...

    @property
    def airborne(self) -> bool: ...

    @property
    def ending(self) -> tuple[str, ApfError | None] | None: ...

    @property
    def watch_mode(self) -> int | None: ...

    @property
    def ready_deadline_s(self) -> float: ...

    @property
    def track_t0_ms(self) -> int | None: ...

    @property
    def duration_s(self) -> float: ...

    @property
    def mode_name(self) -> str: ...

    def wall(self, vehicle_s: float) -> float: ...

    def vehicle_time_s(self, now: float) -> float: ...

    def ask(self, name: str, command: int, *params: float, attempts: int | None = None) -> Transaction: ...

    def transact(self, tx: Transaction, now: float) -> TxState: ...

    def recent_text(self, now: float) -> str: ...

    def refused(self, tx: Transaction, now: float) -> CommandRejected: ...

    def tell(self, *facts: Fact) -> None: ...


class EnvelopeView(FlightView, Protocol):
    """The envelope's view: a phase's, and it may end the flight outright, on any event."""

    def finish(self, reason: str, error: ApfError | None, now: float) -> None: ...

    def advance(self, now: float) -> None: ...

    def taken_over(self, why: str, now: float) -> None: ...
