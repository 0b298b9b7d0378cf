"""The safety envelope in flight: the rules of ``core.envelope`` fed with what the
vehicle shows, and what each does when it fires.

While tracking (and only then: on the ground and in the end's phases nothing
here acts):

* the vehicle's fence, on every position: a breach or a predicted one ends the
  track (exit 7) with ``--fence-action`` (hold, land or rtl). On
  ``--vehicle-pose``, a breach by the estimate alone, the pose inside, is the
  estimate's: a disagreement (exit 16, ``estimate_watch``);
* the divergence watchdog, on every law evaluation, against the tracked point
  (the target kept inside the fence): a divergence ends the track (exit 8),
  with the same action;
* in flight on an external pose (``--vehicle-pose``), from take-off on: a pose
  that stops, or an autopilot that stops giving a position while it still
  talks (it no longer takes the pose), lands the vehicle (exit 11);
* the battery, on every SYS_STATUS or BATTERY_STATUS: below ``--battery-land``
  the track ends and the vehicle lands (exit 9); below ``--battery-warn``, a
  warning, once;
* the autopilot's own failsafes: a HEARTBEAT saying MAV_STATE_CRITICAL, or a
  STATUSTEXT saying a failsafe (or its own fence) acted, ends the track as a
  takeover (exit 5) with the autopilot's words. A mode change is the
  coordinator's takeover watch, which quotes the same words;
* the autopilot's own fence (FENCE_STATUS): a new breach that it acted on is
  a takeover (its mode changed) quoting it; one that it only reported ends the
  track as apf-gcs's own fence would (exit 7, ``--fence-action``).

Before it: a target faster than the vehicle can fly here is a warning, the
first time, with both speeds; and apf-gcs's fence larger than the autopilot's
own (read from FENCE_* or GF_*) is a warning, once both are known.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from apf_gcs.core.envelope import BatteryRule, DivergenceWatchdog, VehicleFence
from apf_gcs.core.fence import Fence
from apf_gcs.core.errors import BatteryLow, FenceBreached, LinkTimeout, PoseLost, TrackingDiverged
from apf_gcs.core.kinds import EndAction, Output
from apf_gcs.core.law import LawOutput
from apf_gcs.mavlink.autopilots import is_failsafe
from apf_gcs.mavlink.dialect import mavlink

from .actions import Say
from .estimate_watch import EstimateWatch
from .ports import Phase

if TYPE_CHECKING:
    from .ports import EnvelopeView

FAILSAFE_TEXT_S = 5.0  # vehicle seconds: the STATUSTEXTs that explain a takeover
FENCE_ACT_S = 1.0  # vehicle seconds an autopilot has to act on its own fence's breach before it "did not act"


class Guard:
    """One flight's envelope: it reads the coordinator's state and ends the track through it."""

    def __init__(self, flight: EnvelopeView) -> None:
        self.f = flight
        cfg = flight.cfg
        self.watchdog = DivergenceWatchdog(cfg.watchdog) if cfg.watchdog is not None else None
        self.battery: BatteryRule = cfg.battery
        self.vehicle_fence: VehicleFence | None = None
        self._said: set[str] = set()
        self._failsafe_said: str | None = None  # a failsafe's STATUSTEXT, until the next HEARTBEAT
        self._autopilot_fence: tuple[float, str] | None = None  # (wall s, what) of its own fence's newest breach
        self._last_eval: tuple[float, float] | None = None  # (vehicle s, wall s) of the last law evaluation
        self.farthest_m = 0.0  # the vehicle's largest horizontal distance from the take-off point, from take-off on
        self.estimate = EstimateWatch(flight)  # its jumps, and its agreement with --vehicle-pose

    @property
    def active(self) -> bool:
        return self.f.current.guarded and self.f.ending is None

    def start(self) -> None:
        """Tracking begins: the fence is centred on the take-off point by now."""
        if self.f.fence is not None and self.f.cfg.vehicle_fence:
            self.vehicle_fence = VehicleFence(self.f.fence, margin_m=self.f.cfg.fence_margin_m)

    def hold_to(self, fence: Fence) -> None:
        """The fence from now on (a landing's floor opened over the pad, or closed again)."""
        if self.vehicle_fence is not None:
            self.vehicle_fence = VehicleFence(fence, margin_m=self.f.cfg.fence_margin_m)

    def describe(self) -> str:
        """The envelope in one line, said as a flight starts."""
        cfg = self.f.cfg
        parts = []
        if cfg.fence is not None:
            held = "the target and the vehicle" if cfg.vehicle_fence else "the target only"
            parts.append(f"fence {cfg.fence.radius_m:g} m about take-off, {cfg.fence.alt_min_m:g}-"
                         f"{cfg.fence.alt_max_m:g} m up ({held}, margin {cfg.fence_margin_m:g} m)")
        w = cfg.watchdog
        parts.append(f"watchdog {w.max_error_m:g} m for {w.max_error_s:g} s" if w is not None
                     else "watchdog off (--max-error 0)")
        b = cfg.battery
        parts.append(f"battery warn {b.warn_pct:g} %, land {b.land_pct:g} %")
        return f"envelope: {'; '.join(parts)}; on a breach or a divergence: {cfg.fence_action}"

    def say_once(self, key: str, text: str, warning: bool = True) -> None:
        if key not in self._said:
            self._said.add(key)
            self.f.outbox.append(Say(text, warning))

    # --- the rules ---------------------------------------------------------------------
    def on_pose(self, now: float) -> None:
        """In flight on an external pose (--vehicle-pose): one that stops leaves the autopilot blind, so the
        vehicle lands (exit 11)."""
        f = self.f
        if f.pose is None or f.pose.sample(f.vehicle_time_s(now), now) is not None:
            return
        age = (now - f.pose.last_rx_mono_s) * f.cfg.speedup
        text = (f"vehicle pose lost: no sample from --vehicle-pose for {age:.1f} s" if math.isfinite(age) else
                "vehicle pose lost: --vehicle-pose never sent a sample")
        f.stats["pose_lost"] += 1
        f.finish(text, PoseLost(text), now)

    def check_link(self, now: float) -> None:
        """LOCAL_POSITION_NED and ATTITUDE keep coming (a LinkTimeout names each that went quiet); on a pose, a
        position that stops while the attitude flows is the pose not taken (PoseLost)."""
        f = self.f
        lim = f.wall(f.cfg.link_timeout_s)
        ages = (("LOCAL_POSITION_NED", now - f.v.position_rx_s), ("ATTITUDE", now - f.v.attitude_rx_s))
        if f.pose is not None and f.airborne and ages[0][1] > lim >= ages[1][1]:
            raise self.pose_not_taken(ages[0][1])
        if any(age > lim for _, age in ages):  # name every stream that went quiet, not just the first
            raise LinkTimeout(" and ".join(name for name, age in ages if age > 0.5 * lim) + " (link lost)", lim)

    def pose_not_taken(self, silent_wall_s: float) -> PoseLost:
        """On an external pose the vehicle still talks but sends no position: its EKF dropped (or rejects) the
        pose (PX4 then sends no LOCAL_POSITION_NED). No lost link: it lands, as on a lost pose."""
        self.f.stats["pose_not_taken"] += 1
        return PoseLost(f"vehicle pose lost: the autopilot's estimate has no position (no LOCAL_POSITION_NED for "
                        f"{silent_wall_s * self.f.cfg.speedup:.1f} s while it still talks): it is not taking "
                        "--vehicle-pose")

    def on_position(self, now: float) -> None:
        v = self.f.v
        self.estimate.on_position(self.active, now)
        if self.f.home_xy_m is not None and v.position_enu_m is not None:
            self.farthest_m = max(self.farthest_m, math.dist(v.position_enu_m[:2], self.f.home_xy_m))
        if not self.active or self.vehicle_fence is None or v.position_enu_m is None:
            return
        breach = self.vehicle_fence.check(v.position_enu_m, v.velocity_enu_m_s)
        if breach is not None and not self.estimate.breach_is_the_estimates(self.vehicle_fence, breach.text, now):
            self.f.stats[f"fence_breach_{breach.where}" + ("_predicted" if breach.predicted else "")] += 1
            self.f.finish(breach.text, FenceBreached(breach.text, self.f.cfg.fence_action), now)

    def on_law(self, t_s: float, out: LawOutput, target_enu_m, target_vel_enu_m_s, now: float) -> None:
        """A law evaluation: the watchdog on the error to the tracked point; the target's speed."""
        f = self.f
        if not self.active or f.v.position_enu_m is None:
            return
        self._speed(target_vel_enu_m_s)
        if self.watchdog is None:
            return
        tracked = f.fence.clamp(target_enu_m, target_vel_enu_m_s)[0] if f.fence is not None else target_enu_m
        error = math.dist(f.v.position_enu_m, tracked)
        verdict = self.watchdog.update(t_s, error, out.saturated or out.horizontal_limited, self._credit(t_s, now))
        if verdict is not None:
            f.stats[f"diverged_{verdict.rule.replace(' ', '_')}"] += 1
            f.finish(verdict.text, TrackingDiverged(verdict.text, f.cfg.fence_action), now)

    def _credit(self, t_s: float, now: float) -> float | None:
        """The vehicle time since the last evaluation that the vehicle flew on our setpoints: no more than the
        wall's at its speed-up, so that a backlog read at once after a stall of this process (the vehicle had no
        setpoints from us meanwhile) counts nothing toward a verdict."""
        last, self._last_eval = self._last_eval, (t_s, now)
        return None if last is None else max(0.0, now - last[1]) * self.f.cfg.speedup

    def target_lost(self) -> None:
        if self.watchdog is not None:
            self.watchdog.reset()

    def _speed(self, target_vel_enu_m_s) -> None:
        f = self.f
        speed = math.hypot(target_vel_enu_m_s[0], target_vel_enu_m_s[1])
        limits = [(f.cfg.law_speed_limit_m_s, "the law's |V_Cr(x,y)| limit, --vcr-limit")]
        if f.cfg.output == Output.VELOCITY and f.profile is not None:
            limits.append((f.profile.speed_limit_m_s(f.v.params), f"the vehicle's {f.profile.speed_param}"))
        known = [(lim, why) for lim, why in limits if lim is not None]
        if not known:
            return
        limit, why = min(known)
        if speed > limit + 0.05:
            self.say_once("speed", f"warning: the target moves at {speed:.1f} m/s, faster than the vehicle can fly "
                                   f"here ({limit:g} m/s: {why}); it will fall behind")

    def on_battery(self, now: float) -> None:
        f, pct = self.f, self.f.v.battery_pct
        verdict = self.battery.verdict(pct)
        if verdict == "warn" or (verdict == "land" and not self.active):
            self.say_once("battery", f"warning: battery at {pct:.0f} % (--battery-warn {self.battery.warn_pct:g} %)")
        elif verdict == "land" and f.cfg.end_action == EndAction.LAND_ON_TARGET:  # on the pad, not where it is
            if f.current.phase is not Phase.LANDING_ON_TARGET:
                f.stats["battery_land"] += 1
                self.say_once("battery", f"battery low: {pct:.0f} % (--battery-land {self.battery.land_pct:g} %): "
                                         "landing on the target now")
                f.advance(now)
        elif verdict == "land":
            text = f"battery low: {pct:.0f} % (--battery-land {self.battery.land_pct:g} %): landing"
            f.stats["battery_land"] += 1
            f.finish(text, BatteryLow(text, "land"), now)

    def _window(self) -> float:
        return self.f.wall(FAILSAFE_TEXT_S) + 0.5

    def failsafe_text(self, now: float) -> str:
        """What the vehicle said of its failsafes lately, and of its own fence."""
        said = [text for t, text in self.f.v.statustext if now - t <= self._window() and is_failsafe(text)]
        if self._autopilot_fence is not None and now - self._autopilot_fence[0] <= self._window():
            said.insert(0, self._autopilot_fence[1])
        return "; ".join(said)

    def on_estimator_reset(self, now: float) -> None:
        self.estimate.on_reset(self.active, now)

    def on_statustext(self, now: float) -> None:
        """A failsafe's STATUSTEXT comes before the HEARTBEAT that shows what it did: it is judged there."""
        f = self.f
        if f.v.statustext:
            self.estimate.on_statustext(self.active, f.v.statustext[-1][1], now)
        if self.active and f.v.statustext and is_failsafe(f.v.statustext[-1][1]):
            self._failsafe_said = f.v.statustext[-1][1]

    def on_autopilot_fence(self, now: float) -> None:
        """A new breach of the autopilot's own fence (FENCE_STATUS): judged at the next HEARTBEAT, which shows
        whether the autopilot acted on it (its FENCE_ACTION) or only reported it."""
        status = self.f.v.fence_status
        if self.active and status is not None:
            entry = mavlink.enums["FENCE_BREACH"].get(status.breach_type)
            what = entry.description.lower() if entry is not None and status.breach_type else "breached"
            self._autopilot_fence = (now, f"its own fence: {what}")

    def on_heartbeat(self, critical: bool, now: float) -> None:
        """After the takeover watch (a mode change is its verdict, quoting what the autopilot said): a
        failsafe that left the mode as it was is a takeover; the autopilot's fence, breached and only
        reported, ends the track as apf-gcs's own fence would."""
        f = self.f
        said, self._failsafe_said = self._failsafe_said, None
        fence = self._autopilot_fence is not None and now - self._autopilot_fence[0] <= self._window()
        if not self.active or f.v.mode != f.watch_mode:
            return
        if fence:
            assert self._autopilot_fence is not None
            if now - self._autopilot_fence[0] < self.f.wall(FENCE_ACT_S):
                return  # ArduCopter's report of the breach may come a heartbeat before its FENCE_ACTION shows
            text = f"fence breached: the autopilot's, {self._autopilot_fence[1]} (it did not act)"
            f.stats["autopilot_fence_breaches"] += 1
            f.finish(text, FenceBreached(text, f.cfg.fence_action), now)
        elif critical or said:
            f.stats["autopilot_failsafes"] += 1
            f.taken_over(f"the autopilot's failsafe: {'MAV_STATE_CRITICAL' if critical else said}", now)

    def on_param(self) -> None:
        """apf-gcs's fence against the autopilot's own, once both are known."""
        f = self.f
        if f.profile is None or f.cfg.fence is None or "autopilot_fence" in self._said:
            return
        theirs = f.profile.autopilot_fence(f.v.params)
        if theirs is None:
            return
        enabled, radius, ceiling = theirs
        ours = f.cfg.fence
        larger = []
        if enabled and radius is not None and ours.radius_m > radius:
            larger.append(f"radius {ours.radius_m:g} m > the autopilot's {radius:g} m")
        if enabled and ceiling is not None and ours.alt_max_m > ceiling:
            larger.append(f"ceiling {ours.alt_max_m:g} m > the autopilot's {ceiling:g} m")
        if larger:
            self.say_once("autopilot_fence", f"warning: apf-gcs's fence is larger than the autopilot's own "
                                             f"({', '.join(larger)}): the autopilot's acts first")
        elif not enabled or (radius is None and ceiling is None):
            self.say_once("autopilot_fence", f"the autopilot's own fence is off or has no distance "
                                             f"({'/'.join(f.profile.fence_params)}): "
                                             "apf-gcs's fence is the only one", warning=False)
        else:
            self._said.add("autopilot_fence")
