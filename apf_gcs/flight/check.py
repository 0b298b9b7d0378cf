"""``apf-gcs --check``: a pre-flight readiness report, without arming or
changing anything on the vehicle.

It listens to the vehicle for a few seconds, asks for its version and for the
parameters that decide what happens when setpoints or the ground link stop,
and prints one row per item: ``ok``, ``NOT READY`` or ``info``. The exit code
is 0 when every item the flight needs is ok, else 4 (the vehicle is not
ready), as a flight would end. Nothing is sent but a GCS HEARTBEAT, message
interval requests, a version request and parameter reads.

:class:`Readiness` is pure: it is fed telemetry events and judged at a given
time, so its verdicts are tested in-process; :func:`check` drives it over a
link.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections import Counter
from dataclasses import dataclass

from apf_gcs.mavlink import telemetry as tm
from apf_gcs.mavlink.autopilots import Profile, autopilot_name, profile_for
from apf_gcs.mavlink.dialect import mavlink
from apf_gcs.mavlink.decode import decode
from apf_gcs.mavlink.link import Link, message_id

from apf_gcs.core.envelope import BatteryRule
from apf_gcs.core.fence import Fence

from .vehicle import VehicleState

OK, NOT_READY, INFO = "ok", "NOT READY", "info"
MULTICOPTERS = {mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_TYPE_HEXAROTOR, mavlink.MAV_TYPE_OCTOROTOR,
                mavlink.MAV_TYPE_TRICOPTER, mavlink.MAV_TYPE_COAXIAL, mavlink.MAV_TYPE_DODECAROTOR,
                mavlink.MAV_TYPE_DECAROTOR}
MAV_TYPE_NAMES = {k: v.name.removeprefix("MAV_TYPE_") for k, v in mavlink.enums["MAV_TYPE"].items()}
CHECK_LISTEN_S = 8.0  # wall seconds of listening, at most (it stops once everything is answered)
OPTIONAL_WAIT_S = 3.0  # a parameter that is only shown is asked for this long (three times)
POSITION_FRESH_S = 1.0  # vehicle-independent: a stream at >= 2 Hz has sent within this
# what a failsafe parameter's value means, where a number alone says little
MEANINGS = {
    "FS_GCS_ENABLE": {0: "off: losing the ground link triggers nothing", 1: "RTL", 2: "continue a mission, else RTL",
                      3: "SmartRTL, else RTL", 4: "SmartRTL, else land", 5: "land", 6: "auto-DO_LAND_START, else RTL",
                      7: "brake, else land"},
    "NAV_DLL_ACT": {0: "off: losing the ground link triggers nothing", 1: "hold", 2: "return", 3: "land",
                    5: "terminate", 6: "lockdown"},
    "COM_OBL_RC_ACT": {0: "position mode", 1: "altitude mode", 2: "manual", 3: "return", 4: "land", 5: "hold",
                       6: "terminate", 7: "lockdown"},
}
UNITS = {"GUID_TIMEOUT": "s", "COM_OF_LOSS_T": "s", "DISARM_DELAY": "s"}


@dataclass(frozen=True)
class Row:
    item: str
    state: str  # OK, NOT_READY or INFO
    detail: str


class Readiness:
    """What the vehicle has shown (the flight's own ``VehicleState``), and the verdict on it
    at a time ``now`` (monotonic s)."""

    def __init__(self, sysid: int, compid: int | None = None, battery: BatteryRule = BatteryRule(),
                 fence: Fence | None = None, pose=None, speedup: float = 1.0, pose_agree_m: float = 0.5) -> None:
        self.sysid, self.speedup = sysid, speedup
        # --vehicle-pose: its feed (forwarded while the check listens); the autopilot must take it
        self.pose, self.pose_agree_m = pose, pose_agree_m
        self.stats: Counter[str] = Counter()
        self.v = VehicleState(wanted_compid=compid, stats=self.stats)
        self.battery, self.fence = battery, fence  # what the flight would hold the vehicle to

    @property
    def heartbeat(self) -> tm.Heartbeat | None:
        return self.v.heartbeat

    @property
    def compid(self) -> int | None:
        return self.v.compid

    @property
    def prearm_ok(self) -> bool | None:
        return self.v.prearm_ok

    @property
    def version(self) -> str | None:
        return self.v.version

    @property
    def params(self) -> dict[str, float]:
        return {n: self.v.params[n] for n in self.wanted_params() if n in self.v.params}

    @property
    def profile(self) -> Profile | None:
        return profile_for(self.heartbeat.autopilot) if self.heartbeat is not None else None

    def wanted_params(self) -> tuple[str, ...]:
        p = self.profile
        return (p.setpoint_timeout_param, *(n for n in p.failsafe_params if n != p.setpoint_timeout_param),
                *p.fence_params, *(n.name for n in p.extnav_params)) if p is not None else ()

    def handle(self, ev: tm.Event, compid: int, now: float) -> None:
        self.v.update(ev, compid, now)

    def complete(self, optional_too: bool) -> bool:
        """What the verdict needs has been answered (the check can stop listening early);
        ``optional_too``: the other parameters as well."""
        p = self.profile
        needed = self.wanted_params() if optional_too else (
            (p.setpoint_timeout_param, *(n.name for n in p.extnav_params if self.pose is not None))
            if p is not None else ())
        return (self.heartbeat is not None and self.prearm_ok is not None and self.version is not None
                and all(n in self.params for n in needed))

    def rows(self, now: float, rate_hz: float) -> list[Row]:
        hb = self.heartbeat
        if hb is None:
            return [Row("vehicle", NOT_READY, f"no HEARTBEAT from system {self.sysid}")]
        p = self.profile
        kind = MAV_TYPE_NAMES.get(hb.mav_type, str(hb.mav_type))
        rows = [Row("vehicle", OK if hb.mav_type in MULTICOPTERS else NOT_READY,
                    f"system {self.sysid}:{self.compid}, {kind}"
                    + ("" if hb.mav_type in MULTICOPTERS else ": apf-gcs flies multicopters"))]
        version = f" {self.version}" if self.version else " (version not reported)"
        if p is None:
            rows.append(Row("autopilot", NOT_READY, f"{autopilot_name(hb.autopilot)}{version}: apf-gcs flies "
                                                    "ArduPilot and PX4"))
            return rows
        rows.append(Row("autopilot", OK, f"{p.name}{version}"))
        status, prearm, position, estimator = (
            Row(g.item, {True: OK, False: NOT_READY, None: INFO}[g.ok], g.shown)
            for g in self.v.gates(now, POSITION_FRESH_S, p.estimator_message))
        rows.append(status)
        rows.append(Row("disarmed", NOT_READY if hb.armed else OK,
                        "armed: apf-gcs arms the vehicle itself, on the ground" if hb.armed else "yes"))
        rows.append(Row("mode", INFO, f"{p.mode_name(hb.custom_mode)} now; the flight uses {p.tracking_mode}, "
                                      f"{p.hold_mode} and {p.land_mode}"))
        rows += [prearm, position, estimator]
        home = self.v.home
        rows.append(Row("home", INFO, f"{home.lat_deg:.6f}, {home.lon_deg:.6f}, {home.alt_m:.1f} m"
                        if home else "not reported yet"))
        rows.append(self._battery_row())
        extnav = {n.name for n in p.extnav_params}
        for name in self.wanted_params():
            if name not in p.fence_params and name not in extnav:
                rows.append(self._param_row(name, p, rate_hz))
        rows.append(self._fence_row(p))
        rows.append(self._extnav_row(p))
        if self.pose is not None:
            rows.append(self.pose_row(now))
        if self.v.last_text:
            rows.append(Row("vehicle says", INFO, self.v.last_text))
        return rows

    def _battery_row(self) -> Row:
        pct = self.v.battery_pct
        if pct < 0:
            return Row("battery", INFO, "not reported (SYS_STATUS battery_remaining -1): the battery rule cannot act")
        low = self.battery.verdict(pct) == "land"
        volts = f", {self.v.battery_v:.2f} V" if self.v.battery_v == self.v.battery_v else ""
        return Row("battery", NOT_READY if low else OK, f"{pct:.0f} %{volts}" + (
            f": below --battery-land {self.battery.land_pct:g} %" if low else
            f" (lands below {self.battery.land_pct:g} %)"))

    def _fence_row(self, p: Profile) -> Row:
        theirs = p.autopilot_fence(self.v.params)
        names = "/".join(p.fence_params)
        if theirs is None:
            return Row("autopilot fence", INFO, f"{names}: no answer to PARAM_REQUEST_READ")
        enabled, radius, ceiling = theirs
        if not enabled:
            return Row("autopilot fence", INFO, f"off ({p.fence_params[0]} {self.v.params[p.fence_params[0]]:g}): "
                                                "apf-gcs's fence is the only one; set the autopilot's too")
        if radius is None and ceiling is None:
            return Row("autopilot fence", INFO, f"{p.fence_params[0]} {self.v.params[p.fence_params[0]]:g} but no "
                                                f"radius or ceiling ({p.fence_params[1]} and {p.fence_params[2]} 0; "
                                                "a fence uploaded as a mission may still hold a polygon)")
        text = ", ".join(s for s in (f"radius {radius:g} m" if radius else "", f"ceiling {ceiling:g} m" if ceiling
                                     else "") if s)
        ours = self.fence
        if ours is not None and ((radius and ours.radius_m > radius) or (ceiling and ours.alt_max_m > ceiling)):
            text += (f"; apf-gcs's ({ours.radius_m:g} m, ceiling {ours.alt_max_m:g} m) is larger: the autopilot's "
                     "acts first")
        return Row("autopilot fence", INFO, text)

    def _extnav_row(self, p: Profile) -> Row:
        """Is the autopilot set up to fly on an external position (--vehicle-pose)? Needed only with one."""
        missing = p.extnav_missing(self.v.params)
        wanted = self.pose is not None
        needed = NOT_READY if wanted else INFO
        if missing is None:
            names = "/".join(n.name for n in p.extnav_params)
            return Row("external navigation", needed, f"{names}: no answer to PARAM_REQUEST_READ")
        if not missing:
            return Row("external navigation", OK if wanted else INFO,
                       "set up for an external position (--vehicle-pose)")
        text = "not set up for an external position: set " + "; ".join(missing) + " (docs/indoors.md)"
        return Row("external navigation", needed, text if wanted else text + "; a GPS flight needs none")

    def pose_row(self, now: float) -> Row:
        """The pose feed, forwarded while the check listens, against the autopilot's estimate: it took it?"""
        sample = self.pose.sample(now * self.speedup, now)
        if sample is None:
            return Row("vehicle pose", NOT_READY, "no sample from --vehicle-pose" + (
                f" ({dict(self.pose.stats)})" if self.pose.stats else ""))
        e, n, u = sample.position_enu_m
        text = f"east {e:.2f}, north {n:.2f}, up {u:.2f} m"
        est = self.v.position_enu_m
        if est is None or now - self.v.position_rx_s > POSITION_FRESH_S:
            return Row("vehicle pose", NOT_READY, text + "; the autopilot has no estimate of its own yet")
        apart = math.dist(est, sample.position_enu_m)
        ok = apart <= self.pose_agree_m
        return Row("vehicle pose", OK if ok else NOT_READY, text + f"; its estimate {apart:.2f} m from it"
                   + ("" if ok else f" (at most {self.pose_agree_m:g} m: the EKF has not taken it)"))

    def _param_row(self, name: str, p: Profile, rate_hz: float) -> Row:
        value = self.params.get(name)
        needed = name == p.setpoint_timeout_param
        if value is None:
            return Row(name, NOT_READY if needed else INFO, "no answer to PARAM_REQUEST_READ")
        unit = UNITS.get(name, "")
        text = f"{value:g}{' ' + unit if unit else ''}"
        if needed:
            period = 1.0 / rate_hz
            ok = value >= 4 * period  # at least four setpoints within it
            how = "the vehicle stops" if p.name == "ArduPilot" else "failsafe"
            return Row(name, OK if ok else NOT_READY, f"{text}: without setpoints that long, {how} "
                                                      f"(apf-gcs sends every {period:g} s)")
        meaning = MEANINGS.get(name, {}).get(int(value)) if value == int(value) else None
        return Row(name, INFO, text + (f" ({meaning})" if meaning else ""))

    def ready(self, now: float, rate_hz: float) -> bool:
        return all(r.state != NOT_READY for r in self.rows(now, rate_hz))


def table(rows: list[Row]) -> str:
    width = max(len(r.item) for r in rows)
    return "\n".join(f"  {r.item:<{width}}  {r.state:<9}  {r.detail}" for r in rows)


async def check(link: Link, sysid: int, compid: int | None, rate_hz: float, listen_s: float,
                heartbeat_timeout_s: float, readiness: Readiness | None = None,
                pose_origin: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Readiness:
    """Listen to the vehicle and ask what the report needs; returns the evidence.

    Waits at most ``heartbeat_timeout_s`` (wall) for the first HEARTBEAT (a
    LinkTimeout after it), then listens until everything is answered, at least
    a second and at most ``listen_s`` (wall). With a pose feed (the readiness's
    ``pose``) it forwards the pose meanwhile, as a flight would, and listens until
    the estimate has taken it (or ``listen_s``).
    """
    from apf_gcs.core.errors import LinkTimeout

    from .pose import PoseForwarder

    r = readiness if readiness is not None else Readiness(sysid, compid)
    forwarding = (asyncio.create_task(PoseForwarder(r.pose, link, r, sysid, r.speedup, pose_origin).run())
                  if r.pose is not None else None)

    def on_message(rx) -> None:
        if rx.sysid != sysid:
            return
        ev = decode(rx.msg)
        if ev is not None:
            r.handle(ev, rx.compid, time.monotonic())

    link.add_listener(on_message)
    reader = asyncio.create_task(link.run_reader())
    try:
        start = time.monotonic()
        while r.heartbeat is None:
            if time.monotonic() - start > heartbeat_timeout_s:
                raise LinkTimeout(f"the HEARTBEAT of system {sysid}", heartbeat_timeout_s)
            link.heartbeat()
            await asyncio.sleep(0.1)
        heard = time.monotonic()
        target = r.compid or 1

        def ask(command: int, *params: float) -> None:  # no ACK awaited: a lost one is asked again
            link.commands.send(sysid, target, command, tuple(params) + (0.0,) * (7 - len(params)))

        for name, hz in (("SYS_STATUS", 2.0), ("LOCAL_POSITION_NED", rate_hz),
                         (r.profile.estimator_message if r.profile is not None else "ESTIMATOR_STATUS", 1.0)):
            ask(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, message_id(name), 1e6 / hz)
        next_ask = 0.0
        while True:
            now = time.monotonic()
            listened = now - heard
            answered = r.complete(optional_too=True) or (listened >= OPTIONAL_WAIT_S and r.complete(optional_too=False))
            taken = r.pose is None or r.pose_row(now).state == OK
            if listened >= listen_s or (answered and listened >= 1.0 and now - r.v.position_rx_s <= POSITION_FRESH_S
                                        and taken):
                return r
            if now >= next_ask:  # ask again each second for what is still unanswered
                next_ask = now + 1.0
                link.heartbeat()
                if r.v.version is None:
                    ask(mavlink.MAV_CMD_REQUEST_MESSAGE, message_id("AUTOPILOT_VERSION"))
                if r.v.home is None:
                    ask(mavlink.MAV_CMD_REQUEST_MESSAGE, message_id("HOME_POSITION"))
                for name in r.wanted_params():
                    if name not in r.params:
                        link.params.request(sysid, target, name)
            await asyncio.sleep(0.05)
    finally:
        for task in (reader, forwarding):
            if task is not None:
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await task
