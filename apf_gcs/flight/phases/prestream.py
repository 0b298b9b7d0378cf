"""PX4 only: a second of hold setpoints before OFFBOARD is asked for (PX4 takes
OFFBOARD only while setpoints already stream, above 2 Hz)."""

from __future__ import annotations

from ..ports import ADVANCE, Next
from .base import Phase, Step


class Prestream(Step):
    phase = Phase.PRESTREAMING
    watches_link = True
    setup = True

    @classmethod
    def applies(cls, flight) -> bool:
        return flight.profile is not None and flight.profile.stream_before_mode

    def enter(self, now: float) -> None:
        self.detail = "before OFFBOARD"
        self.from_ms: int | None = None

    @property
    def streams(self) -> bool:
        return True

    def step(self, now: float) -> Next | None:
        t_ms = self.f.v.time_boot_ms
        if t_ms is None:
            return None
        if self.from_ms is None:
            self.from_ms = t_ms
        if t_ms - self.from_ms >= self.f.cfg.prestream_s * 1000:
            return ADVANCE
        return None
