"""Track: every position becomes a setpoint at once (``Flight._stream``), from the
law on the target's sample. Without a yaw of this moment the vehicle holds;
without a fresh target sample it holds, and a target lost for
``target_lost_end_s`` ends the flight (exit 6). The mission's time 0 is the
first setpoint's; at its duration the plan moves on (the end, or a landing)."""

from __future__ import annotations

from apf_gcs.core.errors import TargetLost

from ..ports import ADVANCE, Finish, Next, TrackEntered, TrackStarts
from .base import Phase, Step


class Track(Step):
    phase = Phase.TRACKING
    watches_link = True
    armed_matters = True
    guarded = True

    def enter(self, now: float) -> None:
        self.f.tell(TrackEntered())
        self.lost_since_ms: int | None = None

    @property
    def streams(self) -> bool:
        return True

    def setpoint(self, t_ms: int, now: float) -> Next | None:
        f = self.f
        if f.stream.held_for_stale_attitude(t_ms):
            return None
        if f.track_t0_ms is None:
            f.tell(TrackStarts(t_ms))
        assert f.track_t0_ms is not None
        mission_t = (t_ms - f.track_t0_ms) / 1000.0
        if mission_t >= f.duration_s:
            return ADVANCE
        sample = f.target.sample(t_ms / 1000.0, now)
        if sample is None:
            f.stream.hold(t_ms)
            f.guard.target_lost()
            self.lost_since_ms = self.lost_since_ms if self.lost_since_ms is not None else t_ms
            f.stats["target_lost_ticks"] += 1
            if (t_ms - self.lost_since_ms) / 1000.0 > f.cfg.target_lost_end_s:
                exc = TargetLost(f"no fresh target sample for {f.cfg.target_lost_end_s:g} s")
                return Finish("target lost", exc)
            return None
        self.lost_since_ms = None
        out = f.stream.track(t_ms, mission_t, sample, f.target.lookahead)
        f.guard.on_law(t_ms / 1000.0, out, sample.position_enu_m, sample.velocity_enu_m_s, now)
        return None
