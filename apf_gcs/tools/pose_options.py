"""The vehicle's own pose from an external positioning system, as options (docs/indoors.md)."""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from apf_gcs.core.argtypes import in_range, number
from apf_gcs.core.frames import POSE_FRAMES
from apf_gcs.core.options import option
from apf_gcs.flight.specs import PoseSpec, parse_pose


def _pose_origin(text: str) -> tuple[float, float, float]:
    """LAT,LON,ALT: degrees, degrees, metres above MSL."""
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected LAT,LON,ALT (degrees, degrees, metres), got {text!r}")
    lat, lon, alt = (number(minimum=None)(x) for x in parts)
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0 and -500.0 <= alt <= 9000.0):
        raise argparse.ArgumentTypeError(f"expected a latitude in -90..90, a longitude in -180..180 and an altitude "
                                         f"in -500..9000 m, got {text!r}")
    return (lat, lon, alt)


@dataclass(frozen=True)
class PoseOptions:
    """The vehicle's own pose from an external positioning system, for flying without GPS (docs/indoors.md)."""

    pose_source: PoseSpec | None = option(
        "--vehicle-pose", None, "the vehicle's pose, forwarded to the autopilot as its position (no GPS): "
        "lps:HOST:PORT (the LPS line format, with a yaw or a quaternion) or mocap:TYPE:HOST:BODY (a motion-capture "
        "system through the motioncapture package: optitrack, vicon, qualisys, vrpn, ...)", parse=parse_pose,
        show=str, default_doc="none: the autopilot has its own position (GPS)")
    pose_frame: str = option("--pose-frame", "enu", "the positioning system's axes, of --vehicle-pose and an lps: "
                             "--target alike: enu, ned, or yup (OptiTrack's default: y up, x east, z south)",
                             choices=tuple(POSE_FRAMES))
    pose_origin: tuple[float, float, float] = option(
        "--pose-origin", (-35.363261, 149.16523, 584.0), "the estimator's origin, LAT,LON,ALT (write "
        "--pose-origin=-35.4,... when it starts with a minus), sent with SET_GPS_GLOBAL_ORIGIN until the vehicle "
        "has one (to PX4 at 0 m above the sea: its EKF2 resets its vision height as if the origin were there): give "
        "your site's, since the compass's declination comes from it", parse=_pose_origin,
        show=lambda v: ",".join(str(x) for x in v), default_doc="ArduPilot SITL's home")
    pose_timeout_s: float = option("--pose-timeout", 0.5, "in flight, no pose sample this long (vehicle "
                                   "seconds, at least half a wall second): the pose is lost and the vehicle lands "
                                   "(exit 11)", parse=in_range(0.05, 10.0, "s"), unit="s")
    pose_agree_m: float = option("--pose-agree-m", 0.5, "the autopilot's estimate within this of the pose it was "
                                 "given at the same vehicle time, horizontally, for --pose-agree-s before arming; in "
                                 "flight apart that long brakes", parse=in_range(0.05, 10.0, "m"), unit="m")
    pose_agree_s: float = option("--pose-agree-s", 0.5, "how long the estimate must agree with the pose before "
                                 "arming, and may disagree in flight before the vehicle brakes",
                                 parse=in_range(0.05, 10.0, "s"), unit="s")
    pose_recover_s: float = option("--pose-recover-s", 2.0, "in flight, apart for this long after the brake: the "
                                   "vehicle lands (exit 16)", parse=in_range(0.1, 30.0, "s"), unit="s")
    pose_max_delay_s: float = option("--pose-max-delay", 0.25, "in flight, the pose's track lagging the estimate's "
                                     "by more than this (vehicle seconds; an estimator fuses a pose up to its own "
                                     "delay parameter): the feed is late and the vehicle lands (exit 16)",
                                     parse=in_range(0.05, 1.0, "s"), unit="s")
