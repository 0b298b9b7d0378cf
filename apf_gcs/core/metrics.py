"""The log schema and the tracking metrics: what every run (offline, live,
on a real autopilot) records per control step, and how its error is scored.
Part of the tracking core: it imports neither the controller nor the simulator."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# The columns of a run's log, in order; the CSV header uses these names.
LOG_COLUMNS = (
    "t_s",
    "target_e_m", "target_n_m", "target_u_m",
    "target_ve_m_s", "target_vn_m_s", "target_vu_m_s",
    "drone_e_m", "drone_n_m", "drone_u_m",
    "drone_ve_m_s", "drone_vn_m_s", "drone_vu_m_s",
    "drone_yaw_enu_rad",
    "v_e_m_s", "v_n_m_s", "v_u_m_s",
    "vc_e_m_s", "vc_n_m_s", "vc_u_m_s",
    "cmd_roll", "cmd_pitch", "cmd_yaw_rate", "cmd_vertical",
    "error_m",
)
COL = {name: i for i, name in enumerate(LOG_COLUMNS)}


def log_row(t_s, target_pos, target_vel, drone_pos, drone_vel, yaw, out) -> list[float]:
    """One log row from a law evaluation (the offline and the live loops share it)."""
    err = math.dist(drone_pos, target_pos)
    return [t_s, *target_pos, *target_vel, *drone_pos, *drone_vel, yaw,
            *out.v_grad_enu_m_s, *out.v_cmd_enu_m_s, *out.commands.as_tuple(), err]


@dataclass(frozen=True)
class Metrics:
    """Tracking quality over the tracking phase (target moving to the end)."""

    rms_error_m: float
    p95_error_m: float
    max_error_m: float
    max_horizontal_error_m: float
    rms_vertical_error_m: float
    mean_error_m: float
    duration_s: float  # of the metrics window
    steps: int  # rows of the whole log
    window_from_s: float = 0.0  # the metrics window, in run time
    window_to_s: float = 0.0

    @classmethod
    def of(cls, err: np.ndarray, dh: np.ndarray, dv: np.ndarray, duration_s: float, steps: int,
           window: tuple[float, float] = (0.0, 0.0)) -> Metrics:
        """From the 3-D, horizontal and vertical errors of the tracking phase."""
        return cls(
            rms_error_m=float(np.sqrt(np.mean(err ** 2))),
            p95_error_m=float(np.percentile(err, 95)),
            max_error_m=float(err.max()),
            max_horizontal_error_m=float(dh.max()),
            rms_vertical_error_m=float(np.sqrt(np.mean(dv ** 2))),
            mean_error_m=float(err.mean()),
            duration_s=duration_s,
            steps=int(steps),
            window_from_s=float(window[0]),
            window_to_s=float(window[1]),
        )

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def metrics(log: np.ndarray, tracking_from_s: float) -> Metrics:
    """Metrics of a log (rows of LOG_COLUMNS) from ``tracking_from_s`` on: the metrics window,
    which ``window_from_s``/``window_to_s`` and ``duration_s`` give. A window past the log's end
    (a run shorter than the start delay) falls back to the whole log: see :func:`window_warning`."""
    t = log[:, COL["t_s"]]
    phase = log[t >= tracking_from_s]
    if len(phase) == 0:
        phase = log
    err = phase[:, COL["error_m"]]
    dh = np.hypot(phase[:, COL["drone_e_m"]] - phase[:, COL["target_e_m"]],
                  phase[:, COL["drone_n_m"]] - phase[:, COL["target_n_m"]])
    dv = phase[:, COL["drone_u_m"]] - phase[:, COL["target_u_m"]]
    tw = phase[:, COL["t_s"]]
    return Metrics.of(err, dh, dv, float(tw[-1] - tw[0]) if len(tw) > 1 else 0.0, len(log),
                      (float(tw[0]), float(tw[-1])))


def window_warning(m: Metrics, tracking_from_s: float) -> str | None:
    """What to say when the metrics window asked for did not fit the run."""
    if m.window_from_s + 1e-9 < tracking_from_s:
        return (f"the metrics window from {tracking_from_s:g} s is past the run's end ({m.window_to_s:g} s): "
                f"the metrics are over the whole run (--metrics-from, or a longer --duration)")
    return None
