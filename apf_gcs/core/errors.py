"""The project's exceptions. Each carries what a user needs in one line."""

from __future__ import annotations


class ApfError(Exception):
    """Base of every error apf-gcs reports to a user; ``exit_code`` is the
    process exit status the command line uses for it."""

    exit_code = 1


class MissionError(ApfError):
    """A mission file (or a file it names) is bad: which file, where, why."""

    exit_code = 2

    def __init__(self, file: str, key: str, reason: str) -> None:
        self.file, self.key, self.reason = file, key, reason
        super().__init__(f"{file}: {key}: {reason}" if key else f"{file}: {reason}")


class ConfigError(ApfError):
    """A bad flag or parameter-file value."""

    exit_code = 2


class LinkTimeout(ApfError):
    """No answer from the vehicle in time."""

    exit_code = 3

    def __init__(self, what: str, timeout_s: float) -> None:
        self.what, self.timeout_s = what, timeout_s
        super().__init__(f"timed out after {timeout_s:g} s waiting for {what}")


class CommandRejected(ApfError):
    """The vehicle answered a command with something other than ACCEPTED."""

    exit_code = 4

    def __init__(self, command: str, result: str, detail: str = "") -> None:
        self.command, self.result, self.detail = command, result, detail
        super().__init__(f"vehicle refused {command}: {result}" + (f" ({detail})" if detail else ""))


class PilotTookOver(ApfError):
    """Someone else changed the vehicle's mode: apf-gcs stops commanding."""

    exit_code = 5


class VehicleNotReady(ApfError):
    """The vehicle answered but did not become ready to fly in time (pre-arm,
    estimator, system status), or is in a state apf-gcs does not start from."""

    exit_code = 4


class TakeoffFailed(ApfError):
    """The vehicle accepted the take-off but did not climb to the altitude in time."""

    exit_code = 4


class TargetLost(ApfError):
    """No fresh target sample for ``--target-lost-end``: the flight was ended."""

    exit_code = 6


class Interrupted(ApfError):
    """Ctrl-C or SIGTERM."""

    exit_code = 130


class SimulatorExited(ApfError):
    """The bundled apf-sim stopped: there is no vehicle any more."""

    exit_code = 3


class VehicleUnreachable(ApfError):
    """The connection to the vehicle cannot be made: refused, no route, no such serial device."""

    exit_code = 3


class EnvelopeError(ApfError):
    """The safety envelope ended the track; ``action`` is what the vehicle is then told to do
    (hold, land or rtl: ``--fence-action``, or land for a low battery)."""

    def __init__(self, text: str, action: str) -> None:
        self.action = action
        super().__init__(text)


class FenceBreached(EnvelopeError):
    """The vehicle left apf-gcs's fence, or was about to."""

    exit_code = 7


class TrackingDiverged(EnvelopeError):
    """The tracking error kept growing beyond what the law and the target's speed explain."""

    exit_code = 8


class BatteryLow(EnvelopeError):
    """The battery went below ``--battery-land``: the vehicle lands."""

    exit_code = 9


class LandingAborted(EnvelopeError):
    """A landing on the target did not touch down (no attempt left, no gate, or the pad stopped reporting):
    the vehicle holds at the approach height."""

    exit_code = 10

    def __init__(self, text: str) -> None:
        super().__init__(text, "hold")


class PoseLost(EnvelopeError):
    """The vehicle's own pose feed (``--vehicle-pose``) went quiet in flight: without it the autopilot has no
    position, so the vehicle lands where it is (the autopilot's own LAND needs none)."""

    exit_code = 11

    def __init__(self, text: str) -> None:
        super().__init__(text, "land")


class ObstacleMarginEntered(ApfError):
    """The vehicle was inside an obstacle's margin (or nearer another vehicle than the separation) at some
    time of the flight or run: the job was not done safely, whatever else went right."""

    exit_code = 12


class FormationBroken(EnvelopeError):
    """A vehicle of a formation was lost (its link, a takeover, its own envelope): the others held their
    slots about the stopped target, then ended with their end action (``action``)."""

    exit_code = 13


class ScheduleSlipped(ApfError):
    """The control schedule slipped past its bound (too many late periods, one gap as long as the autopilot's
    own timeout, or a stretch of slow answers): the vehicle was flown, but the flight is no measurement
    (``flight/schedule.py``)."""

    exit_code = 14


class EstimateJumped(EnvelopeError):
    """The autopilot's position estimate jumped again and again (``flight/estimate_watch.py``): the track ends
    with ``--fence-action``."""

    exit_code = 15


class PoseDisagrees(EnvelopeError):
    """On ``--vehicle-pose``, the autopilot's estimate stayed away from the pose it was given (a late or bad
    feed, an estimator that does not take it): the vehicle lands."""

    exit_code = 16

    def __init__(self, text: str) -> None:
        super().__init__(text, "land")


# Every exit status of apf-gcs and apf-sim, and what it means: docs/reference.md's table is made from this
# (python -m apf_gcs.testing.reference --write), and a test keeps each error class's exit_code in it.
EXIT_CODES: dict[int, str] = {
    0: "the job was done: the mission tracked to its end, then the end action (hold, or land until disarmed); "
       "with `--end land-on-target`, touched down on the target and disarmed",
    1: "an error of apf-gcs's own with no more specific code (a file it could not write, a failure it did not "
       "foresee): one line saying what; the end action was carried out first if it was flying",
    2: "a bad flag, parameter file or mission (one line naming it)",
    3: "no vehicle: none at the connection, no heartbeat, or the link lost in flight (or the bundled simulator "
       "exited, or its lockstep stuck)",
    4: "the vehicle refused a command, did not become ready in time, did not climb to the take-off altitude, or "
       "its setpoint timeout is too long for attitude output",
    5: "someone else took over: a mode change (a pilot, a ground station, the autopilot's own failsafe or fence), "
       "a disarm, or the autopilot's failsafe announced (MAV_STATE_CRITICAL, its STATUSTEXT)",
    6: "the target was lost for `--target-lost-end`",
    7: "the vehicle breached the fence (or its stopping point would have), or the autopilot's own fence reported "
       "a breach it did not act on: `--fence-action` was carried out ([the envelope](safety.md))",
    8: "the tracking diverged (the watchdog): `--fence-action` was carried out",
    9: "the battery went below `--battery-land`: the vehicle landed (with `--end land-on-target`: it lands on the "
       "target instead, and the landing's own code stands)",
    10: "a landing on the target failed (no attempt left, no gate at the approach height, the pad stopped "
        "reporting, or no disarm after touchdown): the vehicle holds ([landing](landing.md))",
    11: "the vehicle's own pose (`--vehicle-pose`) stopped in flight for `--pose-timeout`: the vehicle landed "
        "where it was ([indoors](indoors.md))",
    12: "the vehicle was inside an obstacle's margin at some time of the flight (its estimate; the safety filter "
        "flew it out and the flight went on to its end), or, offline, a run was (`apf-gcs simulate`; for a "
        "formation, offline or live, two vehicles nearer than the separation) ([obstacles](obstacles.md))",
    13: "`apf-gcs formation`: a vehicle was lost (its link, a takeover, its own envelope, a failed take-off); the "
        "others held their slots about the stopped target for `--formation-hold`, then ended with their end "
        "action ([formations](formations.md))",
    14: "the schedule slipped: too many late control periods, one gap between setpoints as long as the "
        "autopilot's own setpoint timeout, or a stretch of setpoints sent over a period after their position "
        "(`--max-late`, `--max-gap`, `--max-slow`): flown to the end, but not a measurement ([safety](safety.md))",
    15: "the position estimate kept jumping (three jumps in 30 s): `--fence-action` was carried out",
    16: "on `--vehicle-pose`, the estimate stayed away from the pose it was given: the vehicle landed "
        "([indoors](indoors.md))",
    130: "interrupted (Ctrl-C, SIGTERM): the end action was carried out first",
}

