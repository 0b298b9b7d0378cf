"""Target sources: where the point to track comes from.

Every source gives :meth:`sample` -> a :class:`TargetSample` (position ENU m,
velocity ENU m/s) or ``None`` when it has nothing fresh (the session's
target-lost reaction then holds the vehicle). Sources:

* :class:`MissionTarget` - the virtual point of a mission file, timed on the
  vehicle's clock (time_boot_ms), so it stays consistent under --speedup.
* :class:`LpsTarget` - an external local positioning feed over UDP (OptiTrack,
  UWB, a ground robot's odometry). One datagram holds one or more lines, each
  a sample in the format of ``core.lps`` (JSON or CSV: ``t,x,y,z`` and
  optionally the velocity and a yaw), in the positioning system's axes
  (``--pose-frame``), converted to the mission's local ENU frame on arrival.
  The same feed is the vehicle's own pose (``flight.pose``).
* :class:`MavlinkTarget` - another MAVLink system, chosen by sysid, followed
  from its LOCAL_POSITION_NED, GLOBAL_POSITION_INT or FOLLOW_TARGET.

For the feeds, V_T is the velocity the message carries where it has one, and
otherwise the output of :class:`VelocityEstimator`: the finite difference of
consecutive accepted samples (their own timestamps), smoothed by a first-order
low-pass with time constant ``tau_s`` (0.3 s): v += (1 - exp(-dt/tau)) (v_raw - v).
Non-finite, duplicate (same t), out-of-order (older t) and implausible (a jump
faster than 30 m/s) samples are rejected and counted in ``stats``.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from apf_gcs.core import frames
from apf_gcs.core.frames import Vec3
from apf_gcs.core.lps import (MAX_ABS_POSITION_M, MAX_LPS_DATAGRAM_BYTES, LpsSample, parse_lps_line,  # noqa: F401
                              parse_lps_sample)
from apf_gcs.core.mission import Trajectory

MAX_SPEED_M_S = 30.0


@dataclass(frozen=True, slots=True)
class TargetSample:
    position_enu_m: Vec3
    velocity_enu_m_s: Vec3
    age_s: float = 0.0  # how far the newest measurement was carried forward (the feed's seconds; a mission: 0)
    others: tuple = ()  # moving obstacles about it now (a formation's other vehicles, in this vehicle's frame)
    # where the mission frame's origin is in this vehicle's frame: a formation's vehicle flies about its own
    # home, and the mission's obstacles are placed about this (a single flight's frame is the mission's)
    mission_origin_enu_m: Vec3 = (0.0, 0.0, 0.0)


LookAhead = Callable[[float, float], tuple[Vec3, Vec3]]  # (vehicle_time_s, dt_s) -> the point dt_s on, its velocity


class TargetSource(Protocol):
    """What a flight asks of a target source: the whole contract of one (subclass :class:`TargetBase`,
    which gives every member but ``sample`` a default)."""

    name: str  # what the summary and the status line call it
    stats: Counter  # what it accepted, rejected and why (the summary's target_stats)

    @property
    def lookahead(self) -> LookAhead | None:
        """Its future where known (a mission's, for the preview law); None: not known (a feed's)."""
        ...

    @property
    def pad(self) -> TargetSource:
        """What a landing on the target lands on (itself, but for :class:`AbovePad`)."""
        ...

    def sample(self, vehicle_time_s: float, now_mono_s: float) -> TargetSample | None:
        """The target now (the flight's ENU frame), or None when nothing fresh is known (the target is lost)."""
        ...

    def start(self, vehicle_time_s: float) -> None:
        """Tracking begins at this vehicle time (a mission's time 0)."""
        ...

    def set_home(self, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        """The follower's home, for a source that converts global positions about it."""
        ...

    async def run(self) -> None:
        """Receive, for as long as the flight runs (a mission's: nothing to receive)."""
        ...


class TargetBase:
    """The defaults of :class:`TargetSource`: no look-ahead, nothing to start, to home or to receive, and
    itself the pad. A new source subclasses this and gives ``sample`` (and ``name``)."""

    name = "target"

    def __init__(self) -> None:
        self.stats: Counter[str] = Counter()

    @property
    def lookahead(self) -> LookAhead | None:
        return None

    @property
    def pad(self) -> TargetSource:
        return self

    def sample(self, vehicle_time_s: float, now_mono_s: float) -> TargetSample | None:
        raise NotImplementedError

    def start(self, vehicle_time_s: float) -> None:
        return None

    def set_home(self, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        return None

    async def run(self) -> None:
        return None


class MissionTarget(TargetBase):
    """The mission's virtual point; mission time 0 is ``start(vehicle_time_s)``."""

    name = "mission"

    def __init__(self, traj: Trajectory) -> None:
        super().__init__()
        self.traj = traj
        self.t0_s: float | None = None

    def start(self, vehicle_time_s: float) -> None:
        self.t0_s = vehicle_time_s

    def mission_time_s(self, vehicle_time_s: float) -> float:
        return vehicle_time_s - (self.t0_s if self.t0_s is not None else vehicle_time_s)

    def sample(self, vehicle_time_s: float, now_mono_s: float) -> TargetSample:
        pos, vel = self.traj.at(self.mission_time_s(vehicle_time_s))
        return TargetSample(pos, vel)

    def _ahead(self, vehicle_time_s: float, dt_s: float) -> tuple[Vec3, Vec3]:
        """The point dt_s from now (either way): a mission's future is known (the preview law)."""
        return self.traj.at(self.mission_time_s(vehicle_time_s) + dt_s)

    @property
    def lookahead(self) -> LookAhead | None:
        return self._ahead


class Offset(TargetBase):
    """Another target source, shifted by a constant ENU offset (``--alt-offset``)."""

    def __init__(self, inner: TargetSource, offset_enu_m: Vec3) -> None:
        self.inner, self.offset_enu_m = inner, offset_enu_m
        self.name, self.stats = inner.name, inner.stats

    def start(self, vehicle_time_s: float) -> None:
        self.inner.start(vehicle_time_s)

    def set_home(self, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        self.inner.set_home(lat_deg, lon_deg, alt_m)

    def sample(self, vehicle_time_s: float, now_mono_s: float) -> TargetSample | None:
        s = self.inner.sample(vehicle_time_s, now_mono_s)
        if s is None:
            return None
        p, o = s.position_enu_m, self.offset_enu_m
        return TargetSample((p[0] + o[0], p[1] + o[1], p[2] + o[2]), s.velocity_enu_m_s, s.age_s)

    @property
    def lookahead(self) -> LookAhead | None:
        """The inner source's look-ahead, shifted (None if it has none, as a feed)."""
        inner, o = self.inner.lookahead, self.offset_enu_m
        if inner is None:
            return None

        def at(vehicle_time_s: float, dt_s: float) -> tuple[Vec3, Vec3]:
            p, v = inner(vehicle_time_s, dt_s)
            return (p[0] + o[0], p[1] + o[1], p[2] + o[2]), v
        return at

    async def run(self) -> None:
        await self.inner.run()


class AbovePad(Offset):
    """The pad (another target source) tracked at a height above it: the approach of a landing on the
    target, whose landing then uses ``pad`` itself."""

    def __init__(self, pad: TargetSource, height_m: float) -> None:
        super().__init__(pad, (0.0, 0.0, height_m))
        self._pad = pad

    @property
    def pad(self) -> TargetSource:
        return self._pad


class VelocityEstimator:
    """Accepts timestamped positions, rejects bad ones, estimates velocity."""

    def __init__(self, tau_s: float = 0.3, stats: Counter | None = None) -> None:
        self.tau_s = tau_s
        self.stats = stats if stats is not None else Counter()
        self.t_s: float | None = None
        self.p: Vec3 | None = None
        self.v: Vec3 = (0.0, 0.0, 0.0)
        self.given_v: Vec3 | None = None

    def reset(self) -> None:
        """Forget the past samples (the sender's clock restarted)."""
        self.t_s, self.p, self.v, self.given_v = None, None, (0.0, 0.0, 0.0), None

    def add(self, t_s: float, p: Vec3, v: Vec3 | None = None) -> bool:
        """One sample in the sender's clock; True if accepted."""
        if not all(math.isfinite(x) for x in (t_s, *p, *(v or ()))):
            self.stats["rejected_non_finite"] += 1
            return False
        if self.t_s is not None:
            if t_s == self.t_s:
                self.stats["rejected_duplicate"] += 1
                return False
            if t_s < self.t_s:
                self.stats["rejected_out_of_order"] += 1
                return False
            dt = t_s - self.t_s
            last = self.p if self.p is not None else p
            raw = ((p[0] - last[0]) / dt, (p[1] - last[1]) / dt, (p[2] - last[2]) / dt)
            if math.hypot(*raw) > MAX_SPEED_M_S:
                self.stats["rejected_jump"] += 1
                return False
            a = 1.0 - math.exp(-dt / self.tau_s)
            self.v = (self.v[0] + a * (raw[0] - self.v[0]), self.v[1] + a * (raw[1] - self.v[1]),
                      self.v[2] + a * (raw[2] - self.v[2]))
        self.t_s, self.p, self.given_v = t_s, (p[0], p[1], p[2]), ((v[0], v[1], v[2]) if v is not None else None)
        self.stats["accepted"] += 1
        return True

    @property
    def velocity(self) -> Vec3:
        return self.given_v if self.given_v is not None else self.v


class FeedTarget(TargetBase):
    """The base of a target fed by timestamped samples, fresh for ``timeout_s`` of wall time: a new feed
    subclasses this, receives in ``run`` and hands each sample to ``accept``."""

    name = "feed"
    PREDICT_MAX_S = 0.5
    clock_rate = 1.0  # the feed's seconds per wall second (a simulated sender's speed-up)

    def __init__(self, timeout_s: float, clock=time.monotonic) -> None:
        super().__init__()
        self.timeout_s = timeout_s
        self.clock = clock  # when a sample came (monotonic s)
        self.est = VelocityEstimator(stats=self.stats)
        self.last_rx_mono_s = -math.inf

    def accept(self, t_s: float, p_enu: Vec3, v_enu: Vec3 | None) -> bool:
        ok = self.est.add(t_s, p_enu, v_enu)
        if ok:
            self.last_rx_mono_s = self.clock()
        return ok

    def sample(self, vehicle_time_s: float, now_mono_s: float) -> TargetSample | None:
        """The newest sample carried forward at its velocity by the time since it came (a 5 Hz beacon
        is up to 0.2 s old: 0.6 m behind a 3 m/s target), at most PREDICT_MAX_S."""
        if self.est.p is None or now_mono_s - self.last_rx_mono_s > self.timeout_s:
            return None
        p, v = self.est.p, self.est.velocity
        age = min(self.PREDICT_MAX_S, max(0.0, now_mono_s - self.last_rx_mono_s) * self.clock_rate)
        return TargetSample((p[0] + v[0] * age, p[1] + v[1] * age, p[2] + v[2] * age), v,
                            max(0.0, now_mono_s - self.last_rx_mono_s) * self.clock_rate)


class LpsTarget(FeedTarget):
    """An external local positioning feed: JSON-line or CSV datagrams over UDP.

    One sender at a time: the ``allow_from`` host (and port, if given), or else the first
    sender whose sample is accepted, until it has been silent for the feed's timeout.
    A sample older than the last accepted one is rejected, and so is one from the future:
    the sender's clock advanced more than FUTURE_S (times ``clock_rate``, a simulated
    sender's speed-up) beyond what our clock allows since the last accepted sample.
    RESYNC_AFTER consecutive such samples that make a timeline of their own are a
    restart (or a jump) of the sender's clock: the feed starts again from them. So one
    bad timestamp costs one sample, and a restarted sender costs RESYNC_AFTER - 1.
    """

    name = "lps"
    FUTURE_S = 1.0
    RESYNC_AFTER = 3

    def __init__(self, host: str, port: int, timeout_s: float,
                 allow_from: tuple[str, int | None] | None = None, clock_rate: float = 1.0,
                 frame: str = "enu") -> None:
        super().__init__(timeout_s)
        self.host, self.port = host, port
        self.frame = frame  # the positioning system's axes (core.frames.POSE_FRAMES)
        self.yaw_enu_rad: float | None = None  # of the newest accepted sample, when it had one
        # called with (t_s, position ENU, velocity ENU, yaw ENU or None) for each accepted sample
        self.on_sample: Callable[[float, Vec3, Vec3, float | None], None] | None = None
        self.allow_from = allow_from
        self.sender: tuple | None = None
        self.transport: asyncio.DatagramTransport | None = None
        self.clock_rate = clock_rate  # sender seconds per wall second (the speed-up of a simulated sender)
        self.future_s = self.FUTURE_S * max(1.0, clock_rate)
        self._off_timeline: list[float] = []  # consecutive samples off the accepted timeline, in their own order
        self._off_rx_s = -math.inf

    def _from_allowed(self, addr: tuple | None, now_mono_s: float) -> bool:
        if addr is None:
            return True
        if self.allow_from is not None:
            host, port = self.allow_from
            return addr[0] == host and (port is None or addr[1] == port)
        if self.sender is None or addr[:2] == self.sender[:2]:
            return True
        if now_mono_s - self.last_rx_mono_s > self.timeout_s:
            return True  # the pinned sender went quiet: the next one may take its place
        return False

    def feed(self, data: bytes, addr: tuple | None = None, now_mono_s: float | None = None) -> None:
        """Parse one datagram (any number of lines) from ``addr``."""
        now = time.monotonic() if now_mono_s is None else now_mono_s
        self.stats["datagrams"] += 1
        if not self._from_allowed(addr, now):
            self.stats["rejected_other_sender"] += 1
            return
        if len(data) > MAX_LPS_DATAGRAM_BYTES:
            self.stats["rejected_oversize"] += 1
            return
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError:
            self.stats["rejected_undecodable"] += 1
            return
        for line in text.splitlines():
            line = line.strip()
            if not line:
                continue
            sample = parse_lps_sample(line)
            if sample is None:
                self.stats["rejected_malformed"] += 1
                continue
            if not self._take_sample(sample, now):
                continue
            if addr is not None and addr[:2] != (self.sender or ())[:2]:
                if self.sender is not None:
                    self.stats["sender_changes"] += 1
                self.sender = addr[:2]

    def _take_sample(self, s: LpsSample, now: float) -> bool:
        """A parsed sample in the system's axes: converted to ENU, judged, and handed on if accepted."""
        f = self.frame
        p = frames.pose_to_enu(s.position, f)
        v = frames.pose_to_enu(s.velocity, f) if s.velocity is not None else None
        try:
            yaw = (frames.pose_yaw_to_enu(s.yaw_rad, f) if s.yaw_rad is not None else
                   frames.pose_quaternion_to_yaw_enu(s.q_wxyz, f) if s.q_wxyz is not None else None)
        except ValueError:  # a body pointing straight up has no heading
            self.stats["rejected_attitude"] += 1
            return False
        if not self._take(s.t_s, p, v, now):
            return False
        self.yaw_enu_rad = yaw
        if self.on_sample is not None:
            self.on_sample(s.t_s, p, self.est.velocity, yaw)
        return True

    def _take(self, t_s: float, p: Vec3, v: Vec3 | None, now: float) -> bool:
        est = self.est
        verdict = None
        if est.t_s is not None and t_s < est.t_s:
            verdict = "rejected_out_of_order"
        elif est.t_s is not None and t_s - est.t_s > (now - self.last_rx_mono_s) * self.clock_rate + self.future_s:
            verdict = "rejected_future"
        if verdict is None:
            self._off_timeline = []
        else:
            run = self._off_timeline
            if run and not run[-1] < t_s <= run[-1] + (now - self._off_rx_s) * self.clock_rate + self.future_s:
                run.clear()  # not a timeline of its own either
            run.append(t_s)
            self._off_rx_s = now
            if len(run) < self.RESYNC_AFTER:
                self.stats[verdict] += 1
                return False
            self.stats["resyncs"] += 1  # a sender's clock restarted or jumped: start again from here
            est.reset()
            self._off_timeline = []
        ok = est.add(t_s, p, v)
        if ok:
            self.last_rx_mono_s = now
        return ok

    async def run(self) -> None:
        loop = asyncio.get_running_loop()
        feed = self.feed

        class Proto(asyncio.DatagramProtocol):
            def datagram_received(self, data, addr):
                feed(data, addr)

        try:
            transport, _ = await loop.create_datagram_endpoint(Proto, local_addr=(self.host, self.port))
        except (OSError, OverflowError) as exc:
            from apf_gcs.core.errors import ConfigError

            raise ConfigError(f"cannot listen for the LPS feed on {self.host}:{self.port}: "
                              f"{getattr(exc, 'strerror', None) or exc}") from None
        self.transport = transport
        try:
            await asyncio.Future()  # until cancelled
        finally:
            transport.close()


class MavlinkTarget(FeedTarget):
    """Another MAVLink system as the target, by sysid.

    LOCAL_POSITION_NED is used as it is: the target must share the follower's
    local origin (two vehicles with the same home, or a robot publishing in the
    same frame). GLOBAL_POSITION_INT and FOLLOW_TARGET are converted to the
    follower's local frame about the follower's HOME_POSITION (``set_home``).
    """

    name = "mavlink"
    TYPES = ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "FOLLOW_TARGET")

    def __init__(self, link, sysid: int, timeout_s: float, prefer: str = "auto", clock_rate: float = 1.0,
                 clock=time.monotonic) -> None:
        super().__init__(timeout_s, clock)
        self.clock_rate = clock_rate  # the target's seconds per wall second (SITL's speed-up)
        self.link, self.sysid, self.prefer = link, sysid, prefer
        self.home: tuple[float, float, float] | None = None
        self._have_local = False

    def set_home(self, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        self.home = (lat_deg, lon_deg, alt_m)

    def on_message(self, msg) -> None:
        from apf_gcs.mavlink import decode as L

        kind = msg.get_type()
        if self.prefer != "auto" and kind != self.prefer:
            return
        if kind == "LOCAL_POSITION_NED":
            self._have_local = True
            p, v_ned, t = L.local_position(msg)
            self.accept(t, frames.ned_to_enu(p), frames.ned_to_enu(v_ned))
            return
        if self._have_local and self.prefer == "auto":
            return  # the local frame, when it is there, wins
        if self.home is None:
            self.stats["waiting_for_home"] += 1
            return
        v: Vec3 | None
        if kind == "GLOBAL_POSITION_INT":
            lat, lon, alt, v, t = L.global_position(msg)
        else:
            lat, lon, alt, v, t = L.follow_target(msg)
        if not all(math.isfinite(x) for x in (lat, lon, alt)):
            self.stats["rejected_non_finite"] += 1
            return
        if abs(lat) > 90 or abs(lon) > 180:
            self.stats["rejected_out_of_range"] += 1
            return
        ned = frames.geodetic_to_ned(lat, lon, alt, *self.home)
        self.accept(t, frames.ned_to_enu(ned), frames.ned_to_enu(v) if v is not None else None)

    async def run(self) -> None:
        with self.link.subscribe(self.TYPES, self.sysid, maxsize=256) as sub:
            while True:
                r = await sub.queue.get()
                self.on_message(r.msg)
