"""The envelope's rules on the autopilot's own position estimate, in flight (``core.estimate``):

* **a jump** (a step its velocity cannot explain: an EKF reset, a lane switch, a glitch; found in
  ``VehicleState``, which re-references the flight's frame by it), or the autopilot's own word of a reset
  (ArduPilot's "EKF3 lane switch" and "reset" STATUSTEXTs; PX4's ODOMETRY reset_counter, which EKF2 steps at each
  reset of its position, velocity or attitude): the flight brakes, on stops of the output stage
  (zero velocity, or a level brake on the measured velocity), for ``jump_quiet_s`` of vehicle time without
  another, then tracks again (a word and a step within SAME_RESET_S are one reset). JUMPS_TO_END of them
  within JUMP_WINDOW_S end the track (exit 15) with ``--fence-action``: an estimate that keeps jumping is not
  one to fly on;
* **a pose the estimate does not follow** (``--vehicle-pose``): apart by more than ``pose_agree_m`` for
  ``pose_agree_s``, the flight brakes while they stay apart; apart for ``pose_recover_s`` more, it lands
  (exit 16), quoting both positions. In the take-off, which the autopilot flies by itself, there is no brake:
  apart for ``pose_agree_s`` lands. The same comparison is what arming waits for (``phases/ready.py``);
* **a late pose** (``--vehicle-pose``): the lag that lines the pose's track up with the estimate's, measured
  wherever the estimate moves (``core.estimate.FeedDelay``), beyond ``pose_max_delay_s`` lands the vehicle
  (exit 16) with the delay in the reason. The take-off's climb shows it first, before the vehicle has flown
  anywhere on the late pose. Where the distance rule lands a take-off first, its reason names the lag it
  found: the climb's, the tracks', or the lift-off's (``core.estimate.LiftOff``: the pose's rise behind the
  estimate's);
* **a fence breach of the estimate alone** (``--vehicle-pose``): the estimate beyond the vehicle's fence while
  the pose is inside ends the flight as a disagreement (exit 16), not as a breach (PX4, its height from
  vision and given its origin's 489 m above the sea, reset its height by them when the vision came back after
  2 s; it is given 0 m now: ``Profile.origin_altitude``).
"""

from __future__ import annotations

import math
from collections import deque
from typing import TYPE_CHECKING

from apf_gcs.core.errors import EstimateJumped, PoseDisagrees
from apf_gcs.core.estimate import FeedDelay, LiftOff, PoseAgreement
from apf_gcs.core.frames import Vec3

from .actions import Say

if TYPE_CHECKING:
    from .ports import EnvelopeView

JUMPS_TO_END = 3
JUMP_WINDOW_S = 30.0  # vehicle seconds
# the autopilot's word of a reset and the step it made of its position, this near in vehicle time, are one
# reset (PX4 SIH, its vision regained after 2 s: ODOMETRY's reset_counter 12 to 14, and a 1.33 m step 36 ms later)
SAME_RESET_S = 1.0
RESET_WORDS = ("lane switch", "reset")  # an EKF's STATUSTEXT of its own reset (with "ekf" in it)


def _show(p: Vec3) -> str:
    return f"({p[0]:.2f}, {p[1]:.2f})"


def _show3(p: Vec3) -> str:
    return f"({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f})"


class EstimateWatch:
    """One flight's watch on its estimate; ``guard.Guard`` feeds it and asks it whether to brake."""

    def __init__(self, flight: EnvelopeView) -> None:
        self.f = flight
        cfg = flight.cfg
        self.agreement = (PoseAgreement(cfg.pose_agree_m, cfg.pose_agree_s, cfg.pose_recover_s)
                          if flight.pose is not None else None)
        self.delay = FeedDelay(cfg.pose_max_delay_s) if flight.pose is not None else None
        self.lift_off = LiftOff()
        self._brake_until_ms = -math.inf
        self.first_pose_brake_ms: int | None = None  # the vehicle time the pose's disagreement first braked
        self._jumps_seen = 0
        self._events_ms: deque[int] = deque(maxlen=JUMPS_TO_END)
        self._last: tuple[int, bool] | None = None  # the last jump's vehicle time, and whether it was one seen

    def braking(self, t_ms: int) -> bool:
        """Must the setpoint of vehicle time ``t_ms`` be a stop?"""
        return t_ms <= self._brake_until_ms

    def on_position(self, active: bool, now: float) -> None:
        """A new position: a jump it confirmed; the pose against it. Acts only while ``active`` (tracking)."""
        f, v = self.f, self.f.v
        t_ms = v.time_boot_ms
        if t_ms is None or v.position_enu_m is None:
            return
        if v.stats["estimate_jumps"] > self._jumps_seen:
            self._jumps_seen = v.stats["estimate_jumps"]
            _, jump, taken_out = v.jumps[-1]
            if active:
                size = math.sqrt(sum(c * c for c in jump))
                how = "its frame re-referenced" if taken_out else "the pose's frame kept"
                self.jumped(t_ms, f"the position estimate jumped {size:.2f} m ({how})", now, seen=True)
        if self.agreement is None or self.delay is None or f.pose is None:
            return
        # the pose as forwarded now (the feed's newest sample, each forwarded as it came), at the vehicle's time
        # now; the estimate compared with the pose of its own time_boot_ms
        newest = f.pose.sample(f.vehicle_time_s(now), now)
        climbing = f.airborne and not active and f.ending is None and not f.current.ending  # the take-off's
        if newest is not None:
            self.agreement.sent(f.vehicle_time_s(now), newest.position_enu_m)
            if not f.airborne:
                self.lift_off.ground(v.position_enu_m[2], newest.position_enu_m[2])
            elif climbing:
                self.lift_off.climb(t_ms / 1000.0, v.position_enu_m[2], f.vehicle_time_s(now),
                                    newest.position_enu_m[2])
        if self._late(t_ms / 1000.0, v.position_enu_m, active or climbing, now):
            return
        verdict = self.agreement.compare(t_ms / 1000.0, v.position_enu_m, vertical=climbing)
        if verdict is None or not (active or climbing):
            return
        assert self.agreement.last is not None  # (compared)
        apart, pose, est = self.agreement.last
        if verdict == "brake" and not climbing:  # (a take-off flies itself: there is no brake but a landing)
            f.stats["pose_disagreement_brakes"] += 1
            self.first_pose_brake_ms = t_ms if self.first_pose_brake_ms is None else self.first_pose_brake_ms
            self._brake_until_ms = t_ms + 1000.0 / f.cfg.rate_hz  # until they agree again
            return
        held_s = f.cfg.pose_agree_s if climbing and verdict == "brake" else f.cfg.pose_agree_s + f.cfg.pose_recover_s
        why = ""
        if climbing:  # a pose that lags the climb: say by how long (the window's measure needs longer)
            lag = self.delay.climb_lag(t_ms / 1000.0, pose[2])
            track_lag = self.delay.delays_s[-1] if self.delay.delays_s else None
            if lag is not None and lag > self.delay.max_delay_s:
                why = f" in the take-off (the pose lags the climb by {lag:.2f} s: a late feed)"
            elif track_lag is not None and track_lag > self.delay.max_delay_s:  # (an estimator that takes its height
                # from the late pose lags with it: the climb's own lag is less, the tracks' still shows)
                why = f" in the take-off (the pose's track lags the estimate's by {track_lag:.2f} s: a late feed)"
            elif (rise := self.lift_off.lag_s(t_ms / 1000.0)) is not None and rise[0] > self.delay.max_delay_s:
                # (... or is held back further than the pose: it rose when the vehicle did, and no more after)
                rose = f"had not risen {rise[0]:.2f} s after the estimate had" if rise[1] else \
                    f"rose {rise[0]:.2f} s after the estimate"
                why = f" in the take-off (the pose {rose}: a late feed)"
            else:
                why = " in the take-off"
        text = (f"pose and estimate disagree: the pose at {_show(pose)}, the estimate at {_show(est)} (ENU m), "
                f"{apart:.2f} m apart for over {held_s:g} s{why}: landing")
        f.stats["pose_disagreed"] += 1
        f.finish(text, PoseDisagrees(text), now)

    def concluded(self, reason: str, error):
        """The flight's end as said, with what the delay watch found after a disagreement ended it: a feed found
        late in the landing that the take-off's disagreement began (PX4, its height from the late pose too, lags
        with it, so that the distance rule acts before the tracks have lined up) names its delay there too."""
        late_s = self.delay.late_s if self.delay is not None else None
        if not isinstance(error, PoseDisagrees) or late_s is None or "late" in reason:
            return reason, error
        text = f"{reason} (the pose's track then found to lag the estimate's by {late_s:.2f} s: a late feed)"
        return text, PoseDisagrees(text)

    def breach_is_the_estimates(self, fence, breach_text: str, now: float) -> bool:
        """A breach of the vehicle's fence by the estimate while the pose of the estimate's own time is inside
        it: what left is the estimate (a reset, a drift), not the vehicle. The flight ends as a disagreement
        (exit 16; True), in words that say so, where a breach would have named the estimate's place as the
        vehicle's."""
        if self.agreement is None or self.agreement.last is None:
            return False
        _, pose, est = self.agreement.last
        if fence.check(pose, (0.0, 0.0, 0.0)) is not None:
            return False
        text = (f"pose and estimate disagree: the estimate at {_show3(est)} is beyond the fence ({breach_text}), "
                f"the pose at {_show3(pose)} inside it (ENU m): landing")
        self.f.stats["pose_disagreed"] += 1
        self.f.finish(text, PoseDisagrees(text), now)
        return True

    def _late(self, t_s: float, estimate: Vec3, flying: bool, now: float) -> bool:
        """The pose's delay measured against this estimate; a late feed ends the flight (True)."""
        delay = self.delay
        assert delay is not None and self.agreement is not None
        delay.add(t_s, estimate)
        delay.measure(*self.agreement.history())
        if delay.late_s is None or not flying:
            return False
        f = self.f
        if f.stats["pose_late"]:
            return True  # (said once: the flight is ending)
        text = (f"pose feed late: the pose's track lags the estimate's by {delay.late_s:.2f} s, beyond the "
                f"{delay.max_delay_s:g} s an estimator fuses (--pose-max-delay; its own delay parameter, "
                f"VISO_DELAY_MS or EKF2_EV_DELAY, says how late it expects the pose): landing")
        f.stats["pose_late"] += 1
        f.finish(text, PoseDisagrees(text), now)
        return True

    def on_statustext(self, active: bool, text: str, now: float) -> None:
        low = text.lower()
        if active and "ekf" in low and any(w in low for w in RESET_WORDS) and self.f.v.time_boot_ms is not None:
            self.jumped(self.f.v.time_boot_ms, f"the autopilot reset its estimate ({text})", now)

    def on_reset(self, active: bool, now: float) -> None:
        """The estimator's reset counter stepped (PX4's ODOMETRY; VehicleState counts them): its own word of a
        reset, braked on as a jump is, while tracking."""
        v = self.f.v
        if active and v.time_boot_ms is not None:
            self.jumped(v.time_boot_ms, f"the autopilot reset its estimate (ODOMETRY reset_counter now "
                                        f"{v.estimator_resets})", now)

    def jumped(self, t_ms: int, what: str, now: float, seen: bool = False) -> None:
        """A jump: ``seen`` in the estimate, or else the autopilot's word of a reset. The one and the other within
        SAME_RESET_S are the same reset: it brakes on, counted once."""
        f = self.f
        last, self._last = self._last, (t_ms, seen)
        self._brake_until_ms = max(self._brake_until_ms, t_ms + 1000.0 * f.cfg.jump_quiet_s)
        if last is not None and last[1] != seen and abs(t_ms - last[0]) <= 1000.0 * SAME_RESET_S:
            self._last = None  # (a third sign is a reset of its own)
            f.stats["estimate_jumps_said_and_seen"] += 1
            return
        f.stats["estimate_jump_brakes"] += 1
        self._events_ms.append(t_ms)
        ev = self._events_ms
        if len(ev) == JUMPS_TO_END and ev[-1] - ev[0] <= 1000.0 * JUMP_WINDOW_S:
            text = f"estimate jumping: {what}, the {JUMPS_TO_END}rd time in {(ev[-1] - ev[0]) / 1000.0:.1f} s"
            return f.finish(text, EstimateJumped(text, f.cfg.fence_action), now)
        f.outbox.append(Say(f"warning: {what}: braking for {f.cfg.jump_quiet_s:g} s", True))

    def summary(self) -> dict:
        v = self.f.v
        out: dict = {"jumps": [{"time_boot_ms": t, "offset_enu_m": [round(c, 3) for c in j], "re_referenced": r}
                               for t, j, r in list(v.jumps)[-20:]],
                     "frame_offset_enu_m": [round(c, 3) for c in v.frame_offset_enu_m]}
        if self.agreement is not None:
            out["pose_agreement"] = self.agreement.summary() | {"first_brake_ms": self.first_pose_brake_ms}
        if self.delay is not None:
            out["pose_delay"] = self.delay.summary()
        return out
