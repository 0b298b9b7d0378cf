"""The local positioning line format: one sample per line, as a target feed
(``--target lps:``) and a vehicle pose feed (``--vehicle-pose lps:``) read it.

JSON::

    {"t": 12.35, "x": 1.0, "y": 2.0, "z": 0.5}                       # t in s, x y z in m
    {"t": 12.40, "x": 1.0, "y": 2.1, "z": 0.5, "vx": 0, "vy": 2.0, "vz": 0}
    {"t": 12.40, "x": 1.0, "y": 2.1, "z": 0.5, "yaw": 1.57}          # yaw in rad
    {"t": 12.40, "x": 1.0, "y": 2.1, "z": 0.5, "qw": 1, "qx": 0, "qy": 0, "qz": 0}

or CSV: ``t,x,y,z``, ``t,x,y,z,yaw``, ``t,x,y,z,vx,vy,vz`` or
``t,x,y,z,vx,vy,vz,yaw``. ``t`` is the sender's clock (seconds, any origin,
increasing). The axes are the positioning system's (``--pose-frame``; ENU by
default, ``core.frames.POSE_FRAMES``); the yaw is a right-handed turn about its
vertical axis from its x axis, the quaternion the rigid body's attitude in its
axes (w first). A line names one of yaw and quaternion, or neither.

Anything else (a bad number, NaN or infinity, a missing key, a value out of
bounds, an over-long line, a quaternion of zero length) is not a sample:
:func:`parse_lps_sample` returns None, and the feed counts it.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

from apf_gcs.core.argtypes import strict_float
from apf_gcs.core.frames import Vec3

MAX_LPS_DATAGRAM_BYTES = 8192
MAX_LPS_LINE_CHARS = 512
MAX_ABS_POSITION_M = 1.0e5  # a local frame: 100 km is already absurd
MAX_ABS_VELOCITY_M_S = 1.0e3
MAX_ABS_TIME_S = 1.0e10  # about 300 years of any clock's origin
MAX_ABS_YAW_RAD = 100.0  # a few turns of any wrap convention
QUATERNION_KEYS = ("qw", "qx", "qy", "qz")


@dataclass(frozen=True, slots=True)
class LpsSample:
    t_s: float
    position: Vec3  # in the positioning system's axes
    velocity: Vec3 | None = None
    yaw_rad: float | None = None  # about its vertical axis
    q_wxyz: tuple[float, float, float, float] | None = None  # the body's attitude in its axes


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number here")


def _numbers(line: str) -> tuple[list[float], float | None, tuple[float, float, float, float] | None] | None:
    """(t x y z [vx vy vz], yaw, quaternion) as the line has them, or None."""
    if line.startswith("{"):
        d = json.loads(line, parse_int=strict_float, parse_float=strict_float, parse_constant=_reject_constant)
        if not isinstance(d, dict):
            return None
        raw = [d["t"], d["x"], d["y"], d["z"]] + ([d["vx"], d["vy"], d["vz"]] if "vx" in d else [])
        yaw = d.get("yaw")
        q = tuple(d[k] for k in QUATERNION_KEYS) if any(k in d for k in QUATERNION_KEYS) else None
        extra = ([yaw] if yaw is not None else []) + list(q or ())
        if not all(type(x) is float for x in raw + extra):  # a bool, a string, a list: not a number
            return None
        if yaw is not None and q is not None:
            return None  # one attitude, not two
        return raw, yaw, q
    parts = [strict_float(x) for x in line.split(",")]
    if len(parts) in (4, 7):
        return parts, None, None
    if len(parts) in (5, 8):
        return parts[:-1], parts[-1], None
    return None


def parse_lps_sample(line: str) -> LpsSample | None:
    """One sample of a line, or None if it is malformed or out of bounds."""
    if len(line) > MAX_LPS_LINE_CHARS:
        return None
    try:
        parsed = _numbers(line)
    except (ValueError, KeyError, TypeError, RecursionError):  # json.JSONDecodeError is a ValueError
        return None
    if parsed is None:
        return None
    nums, yaw, q = parsed
    t, x, y, z = nums[:4]
    if abs(t) > MAX_ABS_TIME_S or max(abs(x), abs(y), abs(z)) > MAX_ABS_POSITION_M:
        return None
    vel = (nums[4], nums[5], nums[6]) if len(nums) == 7 else None
    if vel is not None and max(abs(c) for c in vel) > MAX_ABS_VELOCITY_M_S:
        return None
    if yaw is not None and abs(yaw) > MAX_ABS_YAW_RAD:
        return None
    if q is not None and not 0.5 < math.sqrt(sum(c * c for c in q)) < 2.0:
        return None  # not a rotation (a unit quaternion, give or take a sender's rounding)
    return LpsSample(t, (x, y, z), vel, yaw, q)


def parse_lps_line(line: str) -> tuple[float, Vec3, Vec3 | None] | None:
    """One sample's (t_s, position, velocity or None), or None (a target feed's: no attitude)."""
    s = parse_lps_sample(line)
    return None if s is None else (s.t_s, s.position, s.velocity)
