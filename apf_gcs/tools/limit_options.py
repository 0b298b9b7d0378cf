"""A flight's speed limit and its schedule's bounds, as options (``core.limits``, ``flight/schedule.py``)."""

from __future__ import annotations

from dataclasses import dataclass

from apf_gcs.core.argtypes import in_range, number
from apf_gcs.core.options import option


@dataclass(frozen=True)
class LimitOptions:
    """The speed and acceleration limit on every setpoint, and when a flight's schedule is no measurement's."""

    max_speed_m_s: float | None = option("--max-speed", None, "the largest horizontal speed any setpoint asks "
                                         "for, in velocity and attitude output alike (the summary's limits say "
                                         "how often it bit)", parse=number(minimum=0.1), unit="m/s",
                                         default_doc="the vehicle's own: ArduPilot's LOIT_SPEED, PX4's "
                                                     "MPC_XY_VEL_MAX, the bundled AR Drone's 4.75; at most 2 "
                                                     "with --vehicle-pose")
    max_vertical_m_s: float | None = option("--max-vertical-speed", None, "the largest climb or descent rate any "
                                            "setpoint asks for", parse=number(minimum=0.1), unit="m/s",
                                            default_doc="the vehicle's own: WPNAV_SPEED_UP/DN, MPC_Z_VEL_MAX_UP/"
                                                        "DN, the AR Drone's 0.885; at most 1 with --vehicle-pose")
    max_accel_m_s2: float | None = option("--max-accel", None, "the horizontal command changes by at most this "
                                          "much a second: a target that starts moving, a corner, a turning "
                                          "formation ramp the command instead of stepping it",
                                          parse=number(minimum=0.1), unit="m/s^2",
                                          default_doc="the vehicle's own: WPNAV_ACCEL, MPC_ACC_HOR, the AR "
                                                      "Drone's 2.5")
    max_late: float = option("--max-late", 0.2, "the schedule: a flight with more than this fraction of its control "
                             "periods late (a gap over 1.5 periods between two setpoints sent, in vehicle time) is no "
                             "measurement, and ends 'schedule slipped' (exit 14)", parse=in_range(0.0, 1.0))
    max_gap_s: float | None = option("--max-gap", None, "the schedule: one gap this long between two setpoints "
                                     "sent, in vehicle seconds, ends the flight 'schedule slipped' (exit 14)",
                                     parse=number(minimum=0.05), unit="s",
                                     default_doc="the autopilot's own setpoint timeout, GUID_TIMEOUT or "
                                                 "COM_OF_LOSS_T, as read")
    max_slow: float = option("--max-slow", 0.15, "the schedule: a flight in which more than this fraction of the "
                             "setpoints of some 5 vehicle seconds went out more than one control period (in vehicle "
                             "time) after the position they answer is no measurement, and ends 'schedule slipped' "
                             "(exit 14); not judged in lockstep, where the vehicle waits", parse=in_range(0.0, 1.0))
    failsafe_timeout_s: float = option("--failsafe-timeout", 0.5, "attitude output flies only on an autopilot "
                                       "whose setpoint timeout (GUID_TIMEOUT, COM_OF_LOSS_T) is at most this many "
                                       "vehicle seconds, so that a stalled stream leaves the vehicle tilted no "
                                       "longer (PX4's COM_OF_LOSS_T, a failsafe: at a speed-up N, N times as many, "
                                       "the same wall time)",
                                       parse=in_range(0.1, 60.0, "s"), unit="s")
    set_failsafe_params: bool = option("--set-failsafe-params", False, "attitude output: set the autopilot's "
                                       "setpoint timeout to --failsafe-timeout where it is longer (without it, "
                                       "such a vehicle is refused, exit 4)", switch=True)
