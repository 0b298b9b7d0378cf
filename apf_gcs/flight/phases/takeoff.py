"""Take off: ArduPilot's MAV_CMD_NAV_TAKEOFF (the climb confirms it when its ACK is
lost), or PX4's offboard climb on setpoints (no NAV_TAKEOFF in OFFBOARD). The
take-off point is home: the fence is centred on it. A climb too slow to reach
the altitude in alt / 0.3 m/s + 20 s of vehicle time is a failed take-off
(exit 4), not a lost link.

An autopilot disarms itself when it sits armed on the ground too long
(ArduCopter's DISARM_DELAY, PX4's COM_DISARM_PRFLT: 10 s). A lossy link can
delay the take-off that long; a disarm before the vehicle has left the ground
is therefore that, and the flight arms again (``REARMS`` times at most), where a
disarm once it climbs is a takeover.

On ``--vehicle-pose`` the climb is the feed's test: the vehicle holds at the
altitude until the pose's delay behind the estimate has been measured on the
climb (``core.estimate.FeedDelay``: fresh, or late, which lands it there), for
``FEED_JUDGE_S`` of vehicle time at most, before it tracks on that pose. A
climb whose pose lines up with the estimate at no lag lands it too (exit 16);
one too small to measure is said, and the flight goes on."""

from __future__ import annotations

from apf_gcs.core.errors import LinkTimeout, PoseDisagrees, TakeoffFailed
from apf_gcs.core.estimate import DELAY_SEARCH_S
from apf_gcs.mavlink.dialect import mavlink

from ..actions import Say
from ..commands import Transaction, TxState
from .arm import Arm
from ..ports import ADVANCE, Airborne, Answered, Enter, Finish, Grounded, HomeAt, Next
from .base import Phase, Step


class TakeOff(Step):
    phase = Phase.TAKING_OFF
    watches_link = True
    setup = True
    armed_matters = True
    REARMS = 2  # auto-disarms on the ground taken in the flight's stride
    FEED_JUDGE_S = 5.0  # vehicle s held at the altitude for the pose's delay to be measured on the climb

    def enter(self, now: float) -> None:
        f = self.f
        self.detail = f"to {f.cfg.takeoff_alt_m:g} m"
        self.deadline_ms: float | None = None
        p = f.v.position_enu_m or (0.0, 0.0, 0.0)
        self.xy = (p[0], p[1])
        f.tell(HomeAt(p[0], p[1]))  # home, and the fence's centre: here
        self.z0_m = p[2]
        self.refusal_wait_s: float | None = None
        self.at_alt_s: float | None = None  # vehicle time it reached the altitude
        self.tx: Transaction | None = None
        if f.ap.takeoff_by_command:
            self.tx = f.ask("NAV_TAKEOFF", mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, f.cfg.takeoff_alt_m)
        else:
            f.tell(Answered(), Airborne())  # PX4 spools up and climbs on our setpoints from now on

    @property
    def streams(self) -> bool:
        return self.streams_before_mode()

    def setpoint(self, t_ms: int, now: float) -> Next | None:
        if self.f.airborne:
            self.f.stream.climb(t_ms, self.f.cfg.takeoff_alt_m, self.xy)
        else:
            self.f.stream.hold(t_ms)
        return None

    def disarmed(self, now: float) -> Next | None:
        """The autopilot's auto-disarm on the ground (module docstring): arm again, or,
        after ``REARMS`` of them, a failed take-off (exit 4) on a vehicle left disarmed."""
        f = self.f
        if self.leaving_ground():
            return None  # a disarm in the climb is someone else's doing
        f.tell(Grounded())
        if f.stats["rearms_after_auto_disarm"] >= self.REARMS:
            exc = TakeoffFailed(f"the vehicle disarmed itself on the ground {self.REARMS + 1} times before its "
                                "take-off (its auto-disarm: the take-off command did not get through in time)")
            return Finish(str(exc), exc)
        f.stats["rearms_after_auto_disarm"] += 1
        f.outbox.append(Say("warning: the vehicle disarmed itself on the ground before its take-off; arming again",
                            True))
        return Enter(Arm(f))

    def leaving_ground(self) -> bool:
        p = self.f.v.position_enu_m
        climbing = p is not None and p[2] > self.z0_m + 0.1
        return climbing or self.f.v.landed_state in (mavlink.MAV_LANDED_STATE_TAKEOFF, mavlink.MAV_LANDED_STATE_IN_AIR)

    def step(self, now: float) -> Next | None:
        f = self.f
        if self.tx is not None and not f.airborne:
            if not self._commanded(now):
                return None
            f.tell(Airborne())
        alt = f.cfg.takeoff_alt_m
        if f.v.position_enu_m is None or f.v.time_boot_ms is None:
            return None
        if self.deadline_ms is None:
            self.deadline_ms = f.v.time_boot_ms + (alt / 0.3 + 20.0) * 1000.0
        if f.v.position_enu_m[2] >= alt - (0.05 if f.ap.takeoff_by_command else 0.15):
            if not self._feed_unjudged(f.v.time_boot_ms / 1000.0):
                return ADVANCE
        elif f.v.time_boot_ms > self.deadline_ms:  # a slow climb is not a lost link
            raise TakeoffFailed(f"the vehicle did not climb to {alt:g} m within {alt / 0.3 + 20.0:g} s "
                                f"(it is at {f.v.position_enu_m[2]:.2f} m)")
        return None

    def _feed_unjudged(self, t_s: float) -> bool:
        """Must the vehicle hold at the altitude for the pose's delay to be measured (module docstring)?"""
        delay = self.f.guard.estimate.delay
        if delay is None or delay.judged():
            return False
        if self.at_alt_s is None:
            self.at_alt_s, self.detail = t_s, "holding: the pose's delay measured on the climb"
        if t_s - self.at_alt_s < self.FEED_JUDGE_S:
            return True
        if delay.unclear:  # the climb moved, but the pose's track lines up with the estimate's at no lag
            text = (f"pose feed unclear: the pose's track did not line up with the estimate's at any lag of 0 to "
                    f"{DELAY_SEARCH_S:g} s on the climb (the best, {delay.delays_s[-1]:.2f} s, fits it no better than "
                    f"others): landing")
            raise PoseDisagrees(text)
        self.f.outbox.append(Say(f"warning: the pose's delay behind the estimate was not measured in "
                                 f"{self.FEED_JUDGE_S:g} s at the altitude (the climb showed too little motion); "
                                 "tracking on the pose unchecked for its delay", True))
        return False

    def _commanded(self, now: float) -> bool:
        """Has the vehicle taken NAV_TAKEOFF (by its ACK, or by climbing)? Raises for a refusal or a silence."""
        f, tx = self.f, self.tx
        assert tx is not None
        state = f.transact(tx, now)
        if state in (TxState.PENDING, TxState.TIMEOUT) and tx.sent > 0 and self.leaving_ground():
            state = TxState.ACCEPTED  # the vehicle's climb answers the command: its ACK was lost
            f.stats["takeoff_seen_before_ack"] += 1
        if state is TxState.REFUSED and tx.sent > 1:
            # a resend whose first copy was obeyed (its ACK lost) is refused as "already
            # flying", on ArduCopter as here: the vehicle leaving the ground says so
            if self.leaving_ground():
                state = TxState.ACCEPTED
                f.stats["takeoff_resend_refused_while_climbing"] += 1
            else:
                if self.refusal_wait_s is None:
                    self.refusal_wait_s = now + f.wall(f.cfg.mode_timeout_s)
                if now < self.refusal_wait_s:
                    return False
        if state is TxState.REFUSED:
            raise f.refused(tx, now)
        if state is TxState.TIMEOUT:
            raise LinkTimeout("COMMAND_ACK of NAV_TAKEOFF", tx.waited_s)
        return state is TxState.ACCEPTED
