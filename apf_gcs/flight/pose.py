"""The vehicle's own pose, from an external positioning system, forwarded to the
autopilot (``--vehicle-pose``): flying where there is no GPS.

The feed is an :class:`~apf_gcs.flight.targets.LpsTarget` (the line format of
``core.lps``, in the system's axes, ``--pose-frame``). Each accepted sample goes
out at once, in the vehicle's local NED about the feed's origin:

* ArduPilot: VISION_POSITION_ESTIMATE (and VISION_SPEED_ESTIMATE when the
  sample carries a velocity), its ``usec`` the sample's own timestamp (the
  sender's clock: ArduPilot maps it to its own, and VISO_DELAY_MS is the
  latency it then allows for);
* PX4: ODOMETRY in MAV_FRAME_LOCAL_NED from a vision estimator (PX4 stamps it on
  arrival; EKF2_EV_DELAY is the latency), the attitude only when the sample has
  a yaw, the velocity only when it has one.

The ``reset_counter`` steps when the positioning system's frame jumps (a sample
more than RESET_JUMP_M from where the last one was heading, or the sender's
clock restarting), so the estimator resets to it instead of rejecting it.

SET_GPS_GLOBAL_ORIGIN (``--pose-origin``) goes out every ORIGIN_EVERY_S vehicle
seconds, from the first pose forwarded, until the vehicle reports its
GPS_GLOBAL_ORIGIN: ArduPilot's EKF has no local position without one, and PX4's
EKF2 given an origin before any pose takes its height wrongly (see keep_origin).
PX4 is given the origin at 0 m above the sea (``Profile.origin_altitude``): its
EKF2 resets its height to the vision's as if the origin were at sea level.

What the flight does with the feed's freshness (wait for it before arming, land
when it stops in flight) is the flight machine's: ``machine.Flight.pose``.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import threading
import time
from dataclasses import replace
from typing import TYPE_CHECKING, Protocol

from apf_gcs.core import frames
from apf_gcs.core.errors import ConfigError, LinkTimeout
from apf_gcs.core.frames import Vec3
from apf_gcs.core.lps import LpsSample
from apf_gcs.mavlink.autopilots import ARDUPILOT

from .targets import LpsTarget

if TYPE_CHECKING:
    from collections import Counter

    from apf_gcs.mavlink.autopilots import Profile
    from apf_gcs.mavlink.link import Link

    from .vehicle import VehicleState

RESET_JUMP_M = 0.5
ORIGIN_EVERY_S = 2.0  # vehicle seconds between SET_GPS_GLOBAL_ORIGINs, until the vehicle has one
NAN4 = (math.nan, math.nan, math.nan, math.nan)
NAN3 = (math.nan, math.nan, math.nan)


class VehicleView(Protocol):
    """What the forwarder needs to know of the vehicle: a flight (``machine.Flight``) or ``--check``'s
    readiness (``check.Readiness``) answers it."""

    @property
    def profile(self) -> Profile | None: ...  # from its first HEARTBEAT

    @property
    def v(self) -> VehicleState: ...  # its compid and yaw

    @property
    def stats(self) -> Counter: ...


class PoseForwarder:
    """Sends each accepted pose sample of ``feed`` to the flight's vehicle, in its autopilot's message."""

    def __init__(self, feed: LpsTarget, link: Link, vehicle: VehicleView, sysid: int, speedup: float,
                 origin: tuple[float, float, float]) -> None:
        self.feed, self.link, self.vehicle, self.origin = feed, link, vehicle, origin
        self.sysid, self.speedup = sysid, speedup
        self.stats = vehicle.stats
        self.reset_counter = 0
        self.origin_known = False
        self._last: tuple[float, Vec3, Vec3] | None = None  # (t, p, v) of the last sample sent
        self._resyncs = 0
        self._t0_s: float | None = None  # the sender's clock at its first sample (or since it restarted)
        feed.on_sample = self.on_sample

    def _jumped(self, t_s: float, p: Vec3) -> bool:
        """Did the system's frame jump (or its clock restart) since the last sample?"""
        resyncs = self.feed.stats["resyncs"]
        restarted, self._resyncs = resyncs != self._resyncs, resyncs
        if self._last is None or restarted:
            return self._last is not None
        t0, p0, v0 = self._last
        dt = t_s - t0
        return math.dist(p, (p0[0] + v0[0] * dt, p0[1] + v0[1] * dt, p0[2] + v0[2] * dt)) > RESET_JUMP_M

    def on_sample(self, t_s: float, p_enu: Vec3, v_enu: Vec3, yaw_enu_rad: float | None) -> None:
        f = self.vehicle
        if f.profile is None or f.v.compid is None:
            self.stats["pose_before_heartbeat"] += 1  # nobody to send it to yet
            return
        jumped = self._jumped(t_s, p_enu)
        if jumped:
            self.reset_counter = (self.reset_counter + 1) % 256
            self.stats["pose_resets"] += 1
        if self._t0_s is None or t_s < self._t0_s:  # (a clock of any origin, negative too)
            self._t0_s = t_s
        # after a jump the velocity estimate has the jump in it: the next sample is judged from the new place
        self._last = (t_s, p_enu, (0.0, 0.0, 0.0) if jumped else v_enu)
        usec = round((t_s - self._t0_s) * 1e6) + 1_000_000  # the sample's own time, on the sender's clock from 1 s
        p_ned = frames.enu_to_ned(p_enu)
        given_v = self.feed.est.given_v  # a velocity the system measured (not our finite difference)
        v_ned = frames.enu_to_ned(given_v) if given_v is not None else None
        nav = self.link.external_nav
        if f.profile is ARDUPILOT:
            yaw = yaw_enu_rad if yaw_enu_rad is not None else f.v.yaw_enu_rad  # (its compass's, EK3_SRC1_YAW 1)
            nav.vision_position(usec, p_ned, (0.0, 0.0, frames.yaw_enu_to_ned(yaw or 0.0)), self.reset_counter)
            if v_ned is not None:
                nav.vision_speed(usec, v_ned, self.reset_counter)
        else:
            q = (frames.euler_to_quaternion(0.0, 0.0, frames.yaw_enu_to_ned(yaw_enu_rad))
                 if yaw_enu_rad is not None else NAN4)
            nav.odometry(usec, p_ned, q, v_ned if v_ned is not None else NAN3, self.reset_counter)
        self.stats["pose_sent"] += 1

    async def keep_origin(self) -> None:
        """SET_GPS_GLOBAL_ORIGIN until the vehicle reports an origin (its GPS_GLOBAL_ORIGIN)."""
        with self.link.subscribe(("GPS_GLOBAL_ORIGIN",), self.sysid, maxsize=8) as sub:
            while not self.origin_known:
                # only once the pose flows: PX4's EKF2, given the origin before any external position, put its
                # height that origin's altitude below the pose (489.4 m on PX4 SIH: never ready to arm). And never
                # once armed: on a busy machine PX4's estimate jumped as far in flight, which an origin given again
                # then (its answer lost) would do; an unanswered origin stops with the arming, counted
                if self.vehicle.v.armed:
                    self.stats["pose_origin_unanswered"] += 1
                    break
                profile = self.vehicle.profile
                if profile is not None and self.stats["pose_sent"] > 0:
                    lat_deg, lon_deg, alt_m = self.origin
                    alt_m = alt_m if profile.origin_altitude else 0.0
                    self.link.external_nav.origin(self.sysid, lat_deg, lon_deg, alt_m)
                    self.stats["pose_origin_sent"] += 1
                try:
                    await sub.get(max(0.05, ORIGIN_EVERY_S / self.speedup))
                    self.origin_known = True
                except LinkTimeout:
                    pass
        await asyncio.Future()  # the origin is set: nothing more to do until the flight ends

    async def run(self) -> None:
        async with asyncio.TaskGroup() as tg:
            tg.create_task(self.feed.run())
            tg.create_task(self.keep_origin())


class MocapFeed(LpsTarget):
    """A rigid body of a motion-capture system (``--vehicle-pose mocap:TYPE:HOST:BODY``), read through the
    ``motioncapture`` package (libmotioncapture: one interface to OptiTrack, Vicon, Qualisys, VRPN and
    others) in a daemon thread; each frame goes through the LPS feed's checks as a sample stamped on arrival
    (a system that stops sending leaves the thread waiting, never the process)."""

    name = "mocap"

    def __init__(self, system: str, host: str, body: str, timeout_s: float, clock_rate: float = 1.0,
                 frame: str = "enu") -> None:
        super().__init__(host, 0, timeout_s, clock_rate=clock_rate, frame=frame)
        self.system, self.body = system, body
        self._stop = threading.Event()

    def _connect(self):
        try:
            import motioncapture  # type: ignore[import-not-found]
        except ImportError:
            raise ConfigError("--vehicle-pose mocap: needs the motioncapture package: "
                              "pip install 'apf-gcs[mocap]'") from None
        # the mock system (libmotioncapture's own test backend) takes its bodies where others take a host:
        # mocap:mock:NAME(x,y,z,qw,qx,qy,qz):NAME
        config = {"rigid_bodies": self.host} if self.system == "mock" else {"hostname": self.host}
        try:
            return motioncapture.connect(self.system, config)
        except RuntimeError as exc:
            raise ConfigError(f"cannot connect to the {self.system} system at {self.host}: {exc}") from None

    def _frames(self, mc, loop: asyncio.AbstractEventLoop) -> None:
        """The reading thread: each frame's body, to the event loop."""
        while not self._stop.is_set():
            mc.waitForNextFrame()
            body = mc.rigidBodies.get(self.body)
            with contextlib.suppress(RuntimeError):  # the loop closed meanwhile: the flight is over
                if body is None:
                    loop.call_soon_threadsafe(self.stats.update, {"mocap_body_missing": 1})
                    continue
                p, q = body.position, body.rotation
                sample = LpsSample(0.0, (float(p[0]), float(p[1]), float(p[2])), None, None,
                                   (float(q.w), float(q.x), float(q.y), float(q.z)))
                loop.call_soon_threadsafe(self.arrived, sample)

    def arrived(self, s: LpsSample, now_mono_s: float | None = None) -> None:
        """One frame's body: judged and, if accepted, forwarded like any LPS sample."""
        now = time.monotonic() if now_mono_s is None else now_mono_s
        self.stats["datagrams"] += 1
        if not all(math.isfinite(x) for x in (*s.position, *(s.q_wxyz or ()))):
            self.stats["rejected_non_finite"] += 1
            return
        self._take_sample(replace(s, t_s=now * self.clock_rate), now)

    def _read(self, loop: asyncio.AbstractEventLoop, failed: asyncio.Future) -> None:
        """The daemon thread: connect (a system that does not answer blocks here, never the flight), read."""
        try:
            mc = self._connect()
        except ConfigError as exc:
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(failed.set_exception, exc)
            return
        self._frames(mc, loop)

    async def run(self) -> None:
        loop = asyncio.get_running_loop()
        failed = loop.create_future()  # set only if the connection fails
        threading.Thread(target=self._read, args=(loop, failed), daemon=True, name="mocap").start()
        try:
            await failed
        finally:
            self._stop.set()
