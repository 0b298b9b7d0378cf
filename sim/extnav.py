"""No GPS: the simulated estimator's position from external navigation, as the
real autopilots take it (``SIM_GPS_ENABLE 0``).

With the GPS off, the estimator has a position only from what a companion sends:
ArduPilot's VISION_POSITION_ESTIMATE (VISO_TYPE 1) or PX4's ODOMETRY, in local
NED metres. The estimate is then the newest sample carried forward at the
vehicle's own velocity (dead reckoning), so a sample in the wrong frame flies
the vehicle wrong. As ArduPilot, there is no local position before an origin
(SET_GPS_GLOBAL_ORIGIN; answered with GPS_GLOBAL_ORIGIN); PX4 needs none. A
feed silent for SIM_EXTNAV_LOSS_S makes the estimate lapse: LOCAL_POSITION_NED
stops, and an armed vehicle in the air switches to LAND, as ArduCopter's EKF
failsafe does, with its STATUSTEXT.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable

from apf_gcs.core import frames
from apf_gcs.core.frames import Vec3
from apf_gcs.mavlink.dialect import mavlink

from .vehicle import Landed, Vehicle

MAX_ABS_M = 1.0e5


class ExternalNav:
    """The estimator's external position (its state), and the handlers of the messages that bring it.

    Its ports: the vehicle it estimates for, the counters it counts in, ``say`` (a STATUSTEXT) and
    ``send_origin`` (GPS_GLOBAL_ORIGIN's answer: the origin in degE7, degE7, mm, and the time in us)."""

    def __init__(self, vehicle: Vehicle, stats: Counter, say: Callable[[str], None],
                 send_origin: Callable[[tuple[int, int, int], int], None], needs_origin: bool) -> None:
        self.vehicle, self.stats, self.say, self.send_origin = vehicle, stats, say, send_origin
        self.needs_origin = needs_origin
        self.origin: tuple[int, int, int] | None = None  # degE7, degE7, mm
        self.sample: tuple[float, Vec3] | None = None  # (sim time, ENU m) of the newest
        self.failsafe = False

    @property
    def enabled(self) -> bool:
        return self.vehicle.p("SIM_GPS_ENABLE") == 0.0

    def fresh(self, t_s: float) -> bool:
        """Has the estimator a position now (a recent sample, and an origin where one is needed)?"""
        if self.sample is None or (self.needs_origin and self.origin is None):
            return False
        return t_s - self.sample[0] <= self.vehicle.p("SIM_EXTNAV_LOSS_S")

    def estimate(self, t_s: float, velocity_enu_m_s: Vec3) -> Vec3:
        """The newest sample carried forward at the vehicle's velocity."""
        assert self.sample is not None
        t0, p = self.sample
        age = max(0.0, t_s - t0)
        return (p[0] + velocity_enu_m_s[0] * age, p[1] + velocity_enu_m_s[1] * age, p[2] + velocity_enu_m_s[2] * age)

    def _take(self, ned: Vec3) -> None:
        stats = self.stats
        if not all(math.isfinite(c) and abs(c) <= MAX_ABS_M for c in ned):
            stats["extnav_rejected"] += 1
            return
        stats["extnav_samples"] += 1
        self.sample = (self.vehicle.t_s, frames.ned_to_enu(ned))

    # --- the handlers (the bridge finds on_<message type>) ---------------------------
    def on_vision_position_estimate(self, msg) -> None:
        self._take((msg.x, msg.y, msg.z))

    def on_odometry(self, msg) -> None:
        if msg.frame_id != mavlink.MAV_FRAME_LOCAL_NED:
            self.stats["extnav_unsupported_frame"] += 1
            return
        self._take((msg.x, msg.y, msg.z))

    def on_set_gps_global_origin(self, msg) -> None:
        if not (abs(msg.latitude) <= 900_000_000 and abs(msg.longitude) <= 1_800_000_000):
            self.stats["extnav_rejected_origin"] += 1
            return
        first = self.origin is None
        self.origin = (msg.latitude, msg.longitude, msg.altitude)
        if first:
            self.say("EKF3 IMU0 origin set")
        self.send_origin(self.origin, int(self.vehicle.t_s * 1e6))

    def check(self) -> str | None:
        """Once per step: the EKF failsafe of a feed that stopped in flight; returns its STATUSTEXT."""
        v = self.vehicle
        if not self.enabled or self.sample is None or self.failsafe or not v.armed:
            return None
        if not self.fresh(v.t_s) and v.landed != Landed.ON_GROUND:
            self.failsafe = True
            v.land()
            return "EKF Failsafe: changed to LAND Mode"
        return None
