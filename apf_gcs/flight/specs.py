"""Where the target comes from, as ``--target`` names it: a small union of types.

* :class:`MissionSpec` (``mission``): the mission file's virtual point;
* :class:`LpsSpec` (``lps:HOST:PORT``): a local positioning feed over UDP;
* :class:`MocapSpec` (``mocap:TYPE:HOST:BODY``): a rigid body of a
  motion-capture system, read through the ``motioncapture`` package;
* :class:`MavlinkSpec` (``mavlink:SYSID``): another MAVLink system.

and where the vehicle's own pose comes from, as ``--vehicle-pose`` names it:
an :class:`LpsSpec` or a :class:`MocapSpec`.

``str(spec)`` is the text the option takes back.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from apf_gcs.core.argtypes import mavlink_id


@dataclass(frozen=True, slots=True)
class MissionSpec:
    def __str__(self) -> str:
        return "mission"


@dataclass(frozen=True, slots=True)
class LpsSpec:
    host: str
    port: int

    def __str__(self) -> str:
        return f"lps:{self.host}:{self.port}"


@dataclass(frozen=True, slots=True)
class MavlinkSpec:
    sysid: int

    def __str__(self) -> str:
        return f"mavlink:{self.sysid}"


@dataclass(frozen=True, slots=True)
class MocapSpec:
    system: str  # the motioncapture package's type: optitrack, vicon, qualisys, vrpn, nokov, motionanalysis, mock
    host: str
    body: str

    def __str__(self) -> str:
        return f"mocap:{self.system}:{self.host}:{self.body}"


TargetSpec = MissionSpec | LpsSpec | MocapSpec | MavlinkSpec


def parse_target(text: str) -> TargetSpec:
    """mission | lps:HOST:PORT | mocap:TYPE:HOST:BODY | mavlink:SYSID"""
    kind, _, rest = text.partition(":")
    if kind == "mission" and not rest:
        return MissionSpec()
    if kind == "lps":
        host, _, port = rest.rpartition(":")
        if not host or not port.isdigit() or not 0 <= int(port) <= 65535:
            raise argparse.ArgumentTypeError(f"expected lps:HOST:PORT, got {text!r}")
        return LpsSpec(host, int(port))
    if kind == "mocap":
        return parse_mocap(text)
    if kind == "mavlink":
        return MavlinkSpec(mavlink_id(rest))
    raise argparse.ArgumentTypeError(f"expected mission, lps:HOST:PORT, mocap:TYPE:HOST:BODY or mavlink:SYSID, "
                                     f"got {text!r}")


PoseSpec = LpsSpec | MocapSpec
MOCAP_SYSTEMS = ("optitrack", "optitrack_closed_source", "vicon", "qualisys", "vrpn", "nokov", "motionanalysis",
                 "mock")


def parse_pose(text: str) -> PoseSpec:
    """lps:HOST:PORT | mocap:TYPE:HOST:BODY"""
    kind, _, rest = text.partition(":")
    if kind == "lps":
        spec = parse_target(text)
        assert isinstance(spec, LpsSpec)
        return spec
    if kind == "mocap":
        return parse_mocap(text)
    raise argparse.ArgumentTypeError(f"expected lps:HOST:PORT or mocap:TYPE:HOST:BODY, got {text!r}")


def parse_mocap(text: str) -> MocapSpec:
    """mocap:TYPE:HOST:BODY"""
    system, _, rest = text.removeprefix("mocap:").partition(":")
    host, _, body = rest.rpartition(":")
    if system not in MOCAP_SYSTEMS or not host or not body:
        raise argparse.ArgumentTypeError(f"expected mocap:TYPE:HOST:BODY with TYPE one of "
                                         f"{', '.join(MOCAP_SYSTEMS)}, got {text!r}")
    return MocapSpec(system, host, body)
