"""Ready: system_status STANDBY, the pre-arm bit of SYS_STATUS, a position estimate
(LOCAL_POSITION_NED flowing; the estimator's flags where it sends them: the gates of
``VehicleState.gates``, which ``--check`` shows too) and an ATTITUDE, within
``ready_timeout_s`` (exit 4 naming what is missing). On an
external pose (``--vehicle-pose``) also a fresh pose sample, and the estimate
within ``pose_agree_m`` of the pose forwarded at its own vehicle time for
``pose_agree_s`` (``core.estimate.PoseAgreement``): the autopilot's EKF took
it, and a feed late by more than the EKF allows shows here. Only then
is a mode asked for, so ArduCopter's revert to STABILIZE at the end of its boot
can never catch it."""

from __future__ import annotations

from apf_gcs.core.errors import VehicleNotReady

from ..ports import ADVANCE, Next, ReadyBy
from .base import Phase, Step



class Ready(Step):
    phase = Phase.READYING

    def enter(self, now: float) -> None:
        self.f.tell(ReadyBy(now + self.f.wall(self.f.cfg.ready_timeout_s)))

    def step(self, now: float) -> Next | None:
        f = self.f
        missing = self.not_ready(now)
        if not missing:
            return ADVANCE
        self.detail = missing[0]
        if now >= f.ready_deadline_s:
            raise VehicleNotReady(f"not ready after {f.cfg.ready_timeout_s:g} s: waiting for {', '.join(missing)}"
                                  + (f" (vehicle: {f.v.last_text})" if f.v.last_text else ""))
        return None

    def not_ready(self, now: float) -> list[str]:
        """What the vehicle still lacks before apf-gcs may ask for a mode."""
        v = self.f.v
        missing = [g.wanted for g in v.gates(now, self.f.wall(1.0), self.f.ap.estimator_message) if g.ok is False]
        if self.f.pose is not None:
            missing += self._pose(now)
        if now - v.attitude_rx_s > self.f.wall(1.0):
            missing.append("ATTITUDE")
        if self.f.cfg.battery.verdict(v.battery_pct) == "land":
            missing.append(f"a battery above --battery-land {self.f.cfg.battery.land_pct:g} % "
                           f"(now {v.battery_pct:.0f} %)")
        return missing

    def _pose(self, now: float) -> list[str]:
        f = self.f
        pose = f.pose.sample(f.vehicle_time_s(now), now) if f.pose is not None else None
        if pose is None:
            return ["the vehicle's pose from --vehicle-pose"]
        est, watch = f.v.position_enu_m, f.guard.estimate.agreement
        if est is None or now - f.v.position_rx_s > f.wall(1.0) or watch is None or f.v.time_boot_ms is None:
            return []  # (the position estimate's own line says so)
        cfg = f.cfg
        if watch.last is None or watch.agreed_for(f.v.time_boot_ms / 1000.0) < cfg.pose_agree_s:
            apart = f"now {watch.last[0]:.2f} m from it" if watch.last is not None else "not yet compared"
            return [f"the estimate to take the external pose ({apart}, at most {cfg.pose_agree_m:g} m for "
                    f"{cfg.pose_agree_s:g} s)"]
        return []
