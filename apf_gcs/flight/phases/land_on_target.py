"""Land on the target (``--end land-on-target``): after the track, the landing
of ``core.landing`` flies the vehicle down onto the pad, tracking it
horizontally with the same law and its motion fed forward; the vehicle is
disarmed at touchdown by apf-gcs itself (an autopilot's land detector may
never fire on a moving deck), with MAV_CMD_COMPONENT_ARM_DISARM forced (param2
21196: ArduCopter refuses a disarm it thinks is in flight).

The pad is the target source before the approach height was added (``Flight.pad``).
While the landing is over the pad and inside its gate (``Guidance.floor_open``),
the fence's floor is the pad's height less a metre, for the law and for the
vehicle fence alike, and from then on until the landing ends (an abort's
climb included); before the first descent, and after a failed landing, it is
the fence's own.

Exit reasons: "landed on the target" (exit 0) once the vehicle shows itself
disarmed; a landing that fails (no attempt left, no gate, the pad lost) is a
``LandingAborted`` (exit 10) and the vehicle holds; no disarm shown within 5 s
of vehicle time is an ``end action`` warning on top of that reason.
"""

from __future__ import annotations

from dataclasses import replace

from apf_gcs.core.errors import LandingAborted, LinkTimeout
from apf_gcs.core.kinds import EndAction
from apf_gcs.core.landing import Guidance, Landing, Stage
from apf_gcs.mavlink.dialect import mavlink

from ..actions import Say
from ..commands import Transaction, TxState
from ..ports import ENDED, EndFailed, FenceIs, Finish, Grounded, LandingBegun, Next, Verdict
from ..targets import TargetSample
from .base import Phase, Step

FORCE_DISARM = 21196.0  # MAV_CMD_COMPONENT_ARM_DISARM's param2: disarm even if the vehicle thinks it flies
DISARM_WAIT_S = 5.0


class LandOnTarget(Step):
    phase = Phase.LANDING_ON_TARGET
    watches_link = True
    armed_matters = True
    guarded = True

    @classmethod
    def applies(cls, flight) -> bool:
        return flight.cfg.end_action == EndAction.LAND_ON_TARGET

    def enter(self, now: float) -> None:
        f = self.f
        self.landing = Landing(f.cfg.landing)
        f.tell(LandingBegun(self.landing))
        self.floor_open = False
        self.disarm: Transaction | None = None
        self.detail = "approach"
        self._pad_accepted, self._pad_new_s = -1, 0.0  # the feed's accepted samples, and when they last grew

    @property
    def streams(self) -> bool:
        return True

    def setpoint(self, t_ms: int, now: float) -> Next | None:
        f = self.f
        if f.stream.held_for_stale_attitude(t_ms):
            return None
        assert f.v.position_enu_m is not None and f.track_t0_ms is not None
        t_s = t_ms / 1000.0
        pad = f.pad.sample(t_s, now)
        if pad is not None and self._stale(t_s):
            f.stats["landing_pad_stale"] += 1
            pad = None  # no landing on where the pad was: it is lost for the landing
        # the gate judges the velocity the loops steer with (VelocityBlend's): PX4 SIH's reported velocity
        # drifts from its own position's rate by up to 0.5 m/s, which alone read as a vehicle too fast for the pad
        g = self.landing.step(t_s, f.v.position_enu_m, f.v.steer_velocity_enu_m_s,
                              pad.position_enu_m if pad is not None else None,
                              pad.velocity_enu_m_s if pad is not None else (0.0, 0.0, 0.0),
                              landed=f.v.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND)
        self.detail = g.stage.value + (f", attempt {self.landing.attempt}" if self.landing.attempt > 1 else "")
        # opened over the pad in the first descent, and open from then on until the landing ends (a height
        # estimate that wanders below the floor after a touch of the ground, as PX4 SIH's did, is no breach)
        self._floor(g.floor_open or self.floor_open)
        sample = TargetSample(g.target_enu_m, g.target_vel_enu_m_s)
        mission_t = (t_ms - f.track_t0_ms) / 1000.0
        out = f.stream.track(t_ms, mission_t, sample, self._lookahead(g))
        f.guard.on_law(t_s, out, sample.position_enu_m, sample.velocity_enu_m_s, now)
        if self.landing.stage is Stage.TOUCHDOWN and self.disarm is None:
            self._touched_down(now)
        elif self.landing.stage is Stage.FAILED and f.ending is None:
            self._floor(False)
            text = f"landing aborted: {self.landing.failure}"
            return Finish(text, LandingAborted(text))
        return None

    def _stale(self, t_s: float) -> bool:
        """A feed's pad with no new sample for ``pad_max_age_s`` of the vehicle's time (the setpoints' clock:
        a stall of ours delays both streams alike, so it is no lost pad). A mission's pad is never stale."""
        accepted = self.f.pad.stats.get("accepted", 0)
        if not accepted:
            return False
        if accepted != self._pad_accepted:
            self._pad_accepted, self._pad_new_s = accepted, t_s
        return t_s - self._pad_new_s > self.f.cfg.landing.pad_max_age_s

    def _lookahead(self, g: Guidance):
        """A mission pad's known future, horizontally; the landing's own height and climb rate."""
        ahead = self.f.pad.lookahead if g.track_pad else None
        if ahead is None:
            return None
        z, vz = g.target_enu_m[2], g.target_vel_enu_m_s[2]

        def at(vehicle_time_s: float, dt_s: float):
            p, v = ahead(vehicle_time_s, dt_s)
            return (p[0], p[1], z + vz * dt_s), (v[0], v[1], vz)
        return at

    def _floor(self, open_: bool) -> None:
        """The fence's floor opened down to below the pad (over it, inside the gate), or closed again."""
        f = self.f
        if open_ == self.floor_open or f.fence is None:
            return
        self.floor_open = open_
        f.tell(FenceIs(replace(f.fence, alt_min_m=min(f.fence.alt_min_m, -1.0 + self.landing.pad_z_m))
                       if open_ else f.fence))

    def _touched_down(self, now: float) -> None:
        f = self.f
        td = self.landing.touchdown
        assert td is not None
        f.outbox.append(Say(f"touchdown ({td.how}): {td.error_m:.2f} m from the pad's centre, "
                            f"{td.relative_speed_m_s:.2f} m/s relative to it, {td.vertical_speed_m_s:+.2f} m/s "
                            "vertically; disarming"))
        self.armed_matters = False  # the disarm is ours now
        f.tell(Verdict("landed on the target", None))  # (and the mode is no longer watched)
        self.disarm = f.ask("DISARM", mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, FORCE_DISARM, attempts=4)
        self.deadline_s = now + f.wall(DISARM_WAIT_S)

    def step(self, now: float) -> Next | None:
        f = self.f
        if self.disarm is None:
            return None
        state = f.transact(self.disarm, now)
        if not f.v.armed:
            self.landing.disarmed = True
            f.tell(Grounded())
            if self.landing.failure is not None:  # down and disarmed, but off the pad: not a success
                text = f"landing aborted: {self.landing.failure}"
                f.tell(Verdict(text, LandingAborted(text)))
            return ENDED
        if state is TxState.REFUSED or now >= self.deadline_s:
            why = (str(f.refused(self.disarm, now)) if state is TxState.REFUSED
                   else f"not shown within {DISARM_WAIT_S:g} s")
            text = f"landing aborted: touched down, but the disarm failed ({why})"
            f.tell(Verdict(text, LandingAborted(text)))  # not a success: the vehicle is still armed
            return EndFailed(LinkTimeout("the vehicle to show itself disarmed after touchdown", DISARM_WAIT_S))
        return None
