"""What a live flight shows its recording (``tools/recording.py``'s Channel, behind the ``Recorder`` port).

The session hands it each track row, each line said, and after each wake-up the flight as it is; it sends on:

* the static scene (the mission's path, ENU m, the fence, the obstacles, the pad), once, as soon as the
  take-off point is known, so that the take-off is watched in it;
* every track row, and where no track row shows the vehicle (the take-off, the end) a row of the vehicle
  alone every POSE_EVERY_MS: its target and its command NaN;
* each line said, each new phase and autopilot mode, and the end.

The recording only queues them, off the control path.
"""

from __future__ import annotations

import math
from typing import Protocol

from apf_gcs.core.kinds import EndAction
from apf_gcs.core.metrics import LOG_COLUMNS

from .actions import SETPOINT_COLUMNS
from .machine import Flight, Phase

__all__ = ["LIVE_COLUMNS", "RECORDED_COLUMNS", "Recorder", "Shown"]

POSE_EVERY_MS = 100.0  # a row of the vehicle alone at most this often, and only this long after the newest row:
# never between the track's rows (a period of 50 ms at 20 Hz), which show the vehicle already

# sp_sent: 1 if the setpoint went out, 0 if a newer one of the same read replaced it
LIVE_COLUMNS = LOG_COLUMNS + ("vehicle_time_ms", *SETPOINT_COLUMNS, "sp_sent", "rx_to_tx_ms", "tx_mono_s")
# the recording's rows: the CSV's, and what only a viewer shows (the measured tilt, MAVLink's roll and pitch of
# body FRD in NED; the battery, -1 where unknown)
RECORDED_COLUMNS = LIVE_COLUMNS + ("roll_frd_rad", "pitch_frd_rad", "battery_pct")


class Recorder(Protocol):
    """What a recording takes (tools/recording.py's Channel): it only queues them."""

    def row(self, columns: tuple[str, ...], values: list) -> None: ...

    def event(self, text: str, t_s: float | None = None) -> None: ...

    def scene(self, path_enu_m: list, fence, obstacles: tuple, landing=None) -> None: ...


class Shown:
    """One flight's recording, as far as it has been sent."""

    def __init__(self, recorder: Recorder, flight: Flight, scene_path: list) -> None:
        self.recorder, self.f = recorder, flight
        self.scene_path = scene_path  # the mission's path (ENU m), when the target is a mission
        self._scene_sent = False
        self._recorded_ms = -math.inf  # the vehicle time of the newest row sent
        self._shown = ("", "")  # the phase and the mode last shown

    def _vehicle_s(self) -> float | None:
        """The vehicle's time now, as the rows stamp it (None before any position)."""
        t_ms = self.f.v.time_boot_ms
        return t_ms / 1000.0 if t_ms is not None else None

    def said(self, text: str) -> None:
        self.recorder.event(text, self._vehicle_s())

    def row(self, live_row: list, vehicle_ms: float) -> None:
        """A track row (LIVE_COLUMNS), with what only the viewer shows."""
        self._scene()
        v = self.f.v
        self.recorder.row(RECORDED_COLUMNS, [*live_row, *v.tilt_rad, v.battery_pct])
        self._recorded_ms = vehicle_ms

    def woke(self, end_reason: str) -> None:
        """After a wake-up's actions: the scene and the vehicle, once home is known; the phase and the mode."""
        f = self.f
        if f.home_xy_m is not None:
            self._scene()
            self._pose()
        shown = (f.phase.value, f.mode_name)
        if shown[0] != self._shown[0]:
            self.said(f"phase: {shown[0]}" if f.phase is not Phase.DONE else f"the end: {end_reason}")
        if shown[1] != self._shown[1] and shown[1] not in ("", "-"):  # ("-": no mode heard yet)
            self.said(f"mode: {shown[1]}")
        self._shown = shown

    def _scene(self) -> None:
        if not self._scene_sent:
            self._scene_sent = True
            f = self.f
            self.recorder.scene(self.scene_path, f.fence, f.cfg.obstacles,
                                f.cfg.landing if f.cfg.end_action == EndAction.LAND_ON_TARGET else None)

    def _pose(self) -> None:
        """A row of the vehicle alone, for a position POSE_EVERY_MS newer than the newest row sent."""
        v = self.f.v
        if v.position_enu_m is None or v.time_boot_ms is None or v.time_boot_ms < self._recorded_ms + POSE_EVERY_MS:
            return
        self._recorded_ms = v.time_boot_ms
        values = dict.fromkeys(RECORDED_COLUMNS, math.nan)
        values.update(zip(("drone_e_m", "drone_n_m", "drone_u_m"), v.position_enu_m, strict=True))
        values.update(zip(("drone_ve_m_s", "drone_vn_m_s", "drone_vu_m_s"), v.velocity_enu_m_s, strict=True))
        values.update(drone_yaw_enu_rad=v.yaw_enu_rad if v.yaw_enu_rad is not None else math.nan,
                      vehicle_time_ms=v.time_boot_ms, sp_sent=0.0, roll_frd_rad=v.tilt_rad[0],
                      pitch_frd_rad=v.tilt_rad[1], battery_pct=v.battery_pct)
        self.recorder.row(RECORDED_COLUMNS, list(values.values()))
