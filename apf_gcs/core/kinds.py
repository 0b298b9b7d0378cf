"""The names a flight is configured by, as enums: which law, which output, which attitude stage, which end.

Each is a ``StrEnum``, so it is its own string in options, params files, summaries and logs (``"attitude"``
reads back as ``Output.ATTITUDE``), while the code compares members, never spelled strings.
"""

from __future__ import annotations

from enum import StrEnum


class LawName(StrEnum):
    PAPER = "paper"  # eqs. 11-20 as the paper flies them
    PREVIEW = "preview"  # core.preview: the paper's law on a reference looked ahead, with a velocity loop


class Output(StrEnum):
    VELOCITY = "velocity"  # SET_POSITION_TARGET_LOCAL_NED velocities: the autopilot's own velocity loop
    ATTITUDE = "attitude"  # SET_ATTITUDE_TARGET through an attitude stage (Airframe)


class Airframe(StrEnum):
    AUTO = "auto"  # the bundled AR Drone's stage for it, the multirotor's for any other vehicle
    ARDRONE = "ardrone"  # the paper's eqs. 17-20: a tilt per unit of the law's command
    MULTIROTOR = "multirotor"  # core.airframe.MultirotorStage: a velocity loop to a tilt and a thrust


class EndAction(StrEnum):
    """What a flight does at its end (``--end``; an envelope's verdict: ``--fence-action``, the battery's land)."""

    HOLD = "hold"  # the autopilot's hold mode (BRAKE, AUTO.LOITER)
    LAND = "land"  # its land mode, until it disarms
    RTL = "rtl"  # its return to launch: it flies home and lands itself
    LAND_ON_TARGET = "land-on-target"  # apf-gcs's own landing on the target (flight/phases/land_on_target.py)


MODE_ENDS = (EndAction.HOLD, EndAction.LAND, EndAction.RTL)  # the ends that are an autopilot mode
