"""A scripted vehicle for in-process tests of the flight state machine.

Its NED <-> ENU mapping is written out here by hand, not taken from
apf_gcs.frames, so that a sign slip in the frames module shows as a vehicle
flying the wrong way.

It answers the machine's actions the way ArduPilot Copter or PX4 do (the
behaviours listed in ../shared/*-sitl/README.md), with point-mass kinematics,
on a virtual clock: ``run()`` advances wall time in fixed steps and vehicle
time ``speedup`` times faster. Scenario hooks (``on_command``, the readiness
times, ``mode_sticks``) let a test make it misbehave.
"""

from __future__ import annotations

import math
import random
from dataclasses import replace

from apf_gcs.mavlink import telemetry as tm
from apf_gcs.mavlink.autopilots import ARDUPILOT, PX4
from apf_gcs.flight.machine import (Flight, FlightConfig, Phase, SendAttitude, SendCommand, SendHeartbeat,
                                   SendParamRead, SendParamSet, SendVelocity)
from apf_gcs.mavlink.dialect import mavlink, px4_custom_mode
from apf_gcs.flight.targets import TargetBase, TargetSample

ACCEPTED, DENIED, FAILED = mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_DENIED, mavlink.MAV_RESULT_FAILED
LOST = -1  # what an ``on_command`` hook returns for a command that never arrives: no effect, no ACK


class StillTarget(TargetBase):
    """A target that stands still at a point (or is lost when ``lost``)."""

    name = "still"

    def __init__(self, p=(1.0, 0.4, 1.2)) -> None:  # east 1 m, north 0.4 m, up 1.2 m: asymmetric
        super().__init__()
        self.p, self.lost = p, False

    def sample(self, vehicle_time_s, now_mono_s):
        return None if self.lost else TargetSample(self.p, (0.0, 0.0, 0.0))


class MovingTarget(TargetBase):
    """A target flying east at ``speed`` m/s from (1, 0.4, 1.2), from its first sample on: a step of V_T."""

    name = "moving"

    def __init__(self, speed: float) -> None:
        super().__init__()
        self.speed, self.t0 = speed, None

    def sample(self, vehicle_time_s, now_mono_s):
        self.t0 = vehicle_time_s if self.t0 is None else self.t0
        dt = vehicle_time_s - self.t0
        return TargetSample((1.0 + self.speed * dt, 0.4, 1.2), (self.speed, 0.0, 0.0))


class FakeVehicle:
    def __init__(self, autopilot: str = "ardupilot", *, boot_s: float = 2.0, prearm_s: float = 5.0,
                 ekf_s: float = 8.0, sysid: int = 1, compid: int = 1) -> None:
        self.profile = ARDUPILOT if autopilot == "ardupilot" else PX4
        self.px4 = autopilot == "px4"
        self.sysid, self.compid = sysid, compid
        self.boot_s, self.prearm_s, self.ekf_s = boot_s, prearm_s, ekf_s
        self.t = 0.0  # vehicle time, s
        self.mode = self.profile.mode_number("LOITER" if self.px4 else "STABILIZE")
        self.armed = False
        self.pos = [0.0, 0.0, 0.0]  # ENU
        self.vel = [0.0, 0.0, 0.0]
        self.yaw_ned = 0.0
        self.critical = False
        self.climbing_to: float | None = None
        self.last_setpoint_t = -math.inf
        self.attitude_accel: tuple[float, float, float] | None = None  # ENU, from the newest attitude setpoint
        self.setpoints_before_offboard = 0
        self.sent: list = []  # every action the machine asked for, with the vehicle time
        self.heartbeats_heard: list[float] = []
        self.mode_sticks = True  # False: ACK a mode change and ignore it
        self.on_command = None  # (name, cmd, params) -> result or None for the default
        self.statustext: list[str] = []
        self.telemetry_on = True
        self.gimbal_heartbeats = False
        self.signs_frames = False  # its HEARTBEATs come in signed frames (MAVLink 2 signing set up)
        self.positions_nan = False
        self.velocity_bias_enu = (0.0, 0.0, 0.0)  # the reported velocity's error (PX4's SIH drifts like this)
        self.time_jump_s = 0.0
        self.landed_at: float | None = None
        self.disarm_delay_s: float | None = None  # armed and idle on the ground this long: it disarms (DISARM_DELAY)
        self._idle_since: float | None = None
        self.wind_enu = (0.0, 0.0, 0.0)  # m/s the vehicle is pushed by, whatever it is told (it cannot beat it)
        self.obeys_setpoints = True  # False: a stuck output (setpoints ACKed by nothing, ignored)
        self.battery_drain_pct_s = 0.0  # %/s while armed (0: a full battery that never drains)
        self.battery_pct = 100.0
        # what a PARAM_REQUEST_READ is answered with (and a PARAM_SET changes): the setpoint timeout as the real
        # autopilot's default (its physics below uses it)
        self.params: dict[str, float] = {"COM_OF_LOSS_T": 1.0} if self.px4 else {"GUID_TIMEOUT": 3.0}
        self.fence_status: tm.FenceStatus | None = None  # its own fence's FENCE_STATUS, each second
        # a moving deck, as ArduPilot's ship simulator has: vehicle time -> its centre (E, N) and velocity; a
        # vehicle on the ground within deck_radius_m of the centre moves with it
        self.deck = None
        self.deck_radius_m = 0.5
        self._param_answers: list[str] = []
        # what its estimator reports for where it truly is (t s, ENU m) -> ENU m: the truth, unless a test says
        self.estimate_of = lambda t, pos: pos
        self.estimator_resets = 0  # PX4: its estimator's reset counter, in ODOMETRY (10 Hz); a test steps it

    # --- what it says ---------------------------------------------------------------
    def status(self) -> int:
        if self.t < self.boot_s:
            return mavlink.MAV_STATE_UNINIT if self.px4 else mavlink.MAV_STATE_BOOT
        if self.critical:
            return mavlink.MAV_STATE_CRITICAL
        return mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY

    def events(self, k: int) -> list[tuple[tm.Event, int]]:
        """What it sends at vehicle step k (steps of 10 ms of vehicle time)."""
        out: list[tuple[tm.Event, int]] = []
        if k % 100 == 0:
            if self.fence_status is not None:  # before the HEARTBEAT, as ArduCopter SITL sent them at a breach
                out.append((self.fence_status, self.compid))
            out.append((tm.Heartbeat(mavlink.MAV_TYPE_QUADROTOR, self.profile.autopilot_id, self.mode, self.armed,
                                     self.status(), self.signs_frames), self.compid))
            if self.gimbal_heartbeats:
                out.append((tm.Heartbeat(mavlink.MAV_TYPE_GIMBAL, mavlink.MAV_AUTOPILOT_INVALID, 0, False, 0), 154))
                out.append((tm.Heartbeat(mavlink.MAV_TYPE_QUADROTOR, self.profile.autopilot_id, 0, False, 0), 42))
            out.append((tm.SysStatus(self.t >= self.boot_s + self.prearm_s, self.battery_pct), self.compid))
        if k % 5 == 0 and self.telemetry_on:
            ms = int(round((self.t + self.time_jump_s) * 1000))
            if self.t >= self.boot_s + self.ekf_s:
                est = self.estimate_of(self.t, tuple(self.pos))
                n, e, d = est[1], est[0], -est[2]
                if self.positions_nan:
                    n = math.nan
                ve, vn, vu = (x + b for x, b in zip(self.vel, self.velocity_bias_enu, strict=True))
                out.append((tm.LocalPosition(ms, (n, e, d), (vn, ve, -vu)), self.compid))
            out.append((tm.Attitude(ms, self.yaw_ned, 0.0, 0.0), self.compid))  # (level: no tilt modelled)
            if self.px4 and k % 10 == 0 and self.t >= self.boot_s + self.ekf_s:
                out.append((tm.EstimatorResets(self.estimator_resets % 256), self.compid))
        for text in self.statustext:
            out.append((tm.StatusText(4, text), self.compid))
        self.statustext = []
        for name in self._param_answers:
            out.append((tm.ParamValue(name, self.params[name]), self.compid))
        self._param_answers = []
        return out

    # --- what it does with the machine's actions --------------------------------------------
    def command(self, a: SendCommand) -> int:
        cmd, p = a.command, a.params
        if self.on_command is not None and (res := self.on_command(self, a)) is not None:
            return res
        if cmd == mavlink.MAV_CMD_DO_SET_MODE:
            wanted = px4_custom_mode(int(p[1]), int(p[2])) if self.px4 else int(p[1])
            offboard = self.px4 and wanted == PX4.mode_number("OFFBOARD")
            if offboard and self.t - self.last_setpoint_t > 0.5:
                return ACCEPTED  # PX4 ACKs OFFBOARD with no stream, and stays where it is
            if self.mode_sticks:
                self.mode = wanted
                self.critical = False
            return ACCEPTED
        if cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] == 1:
                if self.t < self.boot_s + self.ekf_s:
                    self.statustext.append("Arm: Need Position Estimate")
                    return FAILED
                self.armed = True
            else:
                self.armed = False
            return ACCEPTED
        if cmd == mavlink.MAV_CMD_NAV_TAKEOFF:
            if self.px4 or self.mode != ARDUPILOT.mode_number("GUIDED") or not self.armed:
                return FAILED
            if self.climbing_to is not None or self.pos[2] > 0.05:
                self.statustext.append("Takeoff: already flying")  # ArduCopter: land_complete is false
                return FAILED
            self.climbing_to = p[6]
            return ACCEPTED
        return ACCEPTED  # stream rates, REQUEST_MESSAGE

    def act(self, a) -> int | None:
        self.sent.append((self.t, a))
        if isinstance(a, SendCommand):
            res = self.command(a)
            return None if res == LOST else res
        if isinstance(a, SendParamSet):
            self.params[a.name] = a.value
        if isinstance(a, (SendParamRead, SendParamSet)):
            if a.name in self.params:
                self._param_answers.append(a.name)
            return None
        if isinstance(a, (SendVelocity, SendAttitude)) and not self.obeys_setpoints:
            return None
        if isinstance(a, SendHeartbeat):
            self.heartbeats_heard.append(self.t)
        elif isinstance(a, SendVelocity):
            self.last_setpoint_t = self.t
            in_control = self.mode == self.profile.mode_number(self.profile.tracking_mode) and self.armed
            if in_control and (self.pos[2] > 0.05 or self.px4):
                n, e, d = a.velocity_ned_m_s
                self.vel = [e, n, -d]
                self.climbing_to = None
                self.attitude_accel = None
        elif isinstance(a, SendAttitude):  # a drag-free multirotor: the tilt is an acceleration
            self.last_setpoint_t = self.t
            in_control = self.mode == self.profile.mode_number(self.profile.tracking_mode) and self.armed
            if in_control and (self.pos[2] > 0.05 or self.px4):
                w, x, y, z = a.q_wxyz  # written out here, not through apf_gcs.frames: an independent check
                roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
                pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
                yaw_ned = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
                forward, right = -9.80665 * math.tan(pitch), 9.80665 * math.tan(roll)  # nose down flies forward
                a_n = forward * math.cos(yaw_ned) - right * math.sin(yaw_ned)
                a_e = forward * math.sin(yaw_ned) + right * math.cos(yaw_ned)
                if self.px4:  # collective thrust, hover at 0.5
                    a_up = (a.thrust / 0.5 - 1.0) * 9.80665
                else:  # ArduPilot: a climb-rate demand, WPNAV_SPEED_UP 2.5 / WPNAV_SPEED_DN 1.5 m/s
                    self.vel[2] = (a.thrust - 0.5) / 0.5 * (2.5 if a.thrust >= 0.5 else 1.5)
                    a_up = 0.0
                self.attitude_accel = (a_e, a_n, a_up)
                self.climbing_to = None
        return None

    def physics(self, dt: float) -> None:
        self.t += dt
        if self.armed:
            self.battery_pct = max(0.0, self.battery_pct - self.battery_drain_pct_s * dt)
        timeout_s = self.params.get("COM_OF_LOSS_T" if self.px4 else "GUID_TIMEOUT", 1.0 if self.px4 else 3.0)
        if self.px4 and self.mode == PX4.mode_number("OFFBOARD") and self.t - self.last_setpoint_t > timeout_s:
            self.mode, self.critical = PX4.mode_number("POSCTL"), True  # COM_OF_LOSS_T failsafe
            self.vel = [0.0, 0.0, 0.0]
            self.statustext.append("Failsafe activated")
        tracking = self.mode == self.profile.mode_number(self.profile.tracking_mode)
        if not self.px4 and tracking and self.t - self.last_setpoint_t > timeout_s:
            self.vel = [0.0, 0.0, 0.0]  # ArduPilot's GUID_TIMEOUT: without setpoints it stops
        landing = self.mode == self.profile.mode_number(self.profile.land_mode)
        if self.mode == self.profile.mode_number(self.profile.rtl_mode) and self.armed:  # home at 1 m/s, then down
            d = math.hypot(self.pos[0], self.pos[1])
            self.vel = [-self.pos[0] / d, -self.pos[1] / d, 0.0] if d > 0.2 else [0.0, 0.0, -1.0]
            landing = d <= 0.2
        elif landing and self.armed:
            self.vel = [0.0, 0.0, -1.0]
        elif self.mode == self.profile.mode_number(self.profile.hold_mode):
            self.vel = [0.0, 0.0, 0.0]
        if self.climbing_to is not None and self.armed:
            self.vel = [0.0, 0.0, 1.0 if self.pos[2] < self.climbing_to else 0.0]
        elif self.attitude_accel is not None and self.mode == self.profile.mode_number(self.profile.tracking_mode):
            for i in range(3):
                self.vel[i] += self.attitude_accel[i] * dt
        if not self.armed:
            self.vel = [0.0, 0.0, min(0.0, self.vel[2])]
        if self.deck is not None and self.pos[2] <= 0.0 and self.vel[2] <= 0.0:
            (ce, cn), (ve, vn) = self.deck(self.t)
            if math.hypot(self.pos[0] - ce, self.pos[1] - cn) <= self.deck_radius_m:
                self.vel = [ve, vn, 0.0]  # carried (and reported as its velocity, as on a ship's deck)
        # the wind pushes what flies on our setpoints; the autopilot's own modes hold against it
        pushed = self.armed and self.pos[2] > 0.05 and self.mode == self.profile.mode_number(self.profile.tracking_mode)
        for i in range(3):
            self.pos[i] += (self.vel[i] + (self.wind_enu[i] if pushed else 0.0)) * dt
        if self.pos[2] <= 0.0:
            self.pos[2] = 0.0
            descending = self.vel[2] < 0
            if self.vel[2] <= 0:  # on the ground it neither sinks nor slides
                self.vel = [0.0, 0.0, 0.0]

            if descending and self.armed and landing:
                self.armed = False  # touched down in LAND (or at the end of RTL): disarm
        self._auto_disarm()

    def _auto_disarm(self) -> None:
        """ArduCopter's DISARM_DELAY, PX4's COM_DISARM_PRFLT: armed, idle on the ground, for too long."""
        delay = self.disarm_delay_s
        if delay is None or not self.armed or self.pos[2] > 0.0 or self.climbing_to is not None:
            self._idle_since = None
        elif self._idle_since is None:
            self._idle_since = self.t
        elif self.t - self._idle_since >= delay:
            self.armed, self._idle_since = False, None


def fly(flight: Flight, vehicle: FakeVehicle, speedup: float, max_wall_s: float = 600.0,
        until=None, wall_step_s: float = 0.01, stall=None, loss: float = 0.0, seed: int = 0,
        answer=None) -> Flight:
    """Drive a machine against the fake vehicle on a virtual clock until it is done
    (or ``until(flight, vehicle)`` is true).

    ``stall(flight, vehicle)`` may return a number of wall seconds for which the controller's
    process stops: the vehicle flies on, and what it sent meanwhile is then read as one backlog,
    acted on at its end (as the adapter does), before the next tick.
    ``loss``: each message, either way, is lost with this probability.
    ``answer(flight)`` may return the wall seconds each setpoint sent took to go out after its position arrived
    (a loaded machine's slow answers), as the adapter tells the machine from its log rows.
    """
    rng = random.Random(seed)
    kept = (lambda: rng.random() >= loss) if loss else (lambda: True)
    now = 1000.0
    flight.start(now)
    k = 0
    vehicle_dt = 0.01
    steps = max(1, int(round(wall_step_s * speedup / vehicle_dt)))
    while flight.phase is not Phase.DONE and now < 1000.0 + max_wall_s:
        if stall is not None and (stall_s := stall(flight, vehicle)):
            backlog = []
            for _ in range(int(round(stall_s * speedup / vehicle_dt))):
                vehicle.physics(vehicle_dt)
                k += 1
                backlog += vehicle.events(k)
            now += stall_s
            for ev, compid in backlog:
                flight.handle(ev, vehicle.sysid, compid, now)
            pump(flight, vehicle, now, newest_setpoint_only=True, answer=answer)
        for _ in range(steps):
            vehicle.physics(vehicle_dt)
            k += 1
            for ev, compid in vehicle.events(k):
                if kept():
                    flight.handle(ev, vehicle.sysid, compid, now)
                pump(flight, vehicle, now, kept, answer=answer)
        now += wall_step_s
        flight.tick(now)
        pump(flight, vehicle, now, kept, answer=answer)
        if until is not None and until(flight, vehicle):
            break
    return flight


def pump(flight: Flight, vehicle: FakeVehicle, now: float, kept=lambda: True, newest_setpoint_only=False,
         answer=None) -> None:
    """The machine's actions carried out, as the adapter does (``newest_setpoint_only``: a backlog's, of which
    only the newest setpoint goes out, the rest dropped), each lost with the link's ``kept``."""
    actions = flight.take_outbox()
    setpoints = [a for a in actions if isinstance(a, (SendVelocity, SendAttitude))]
    newest_ms = max((a.time_boot_ms for a in setpoints), default=0)
    dropped = 0
    for a in actions:
        if isinstance(a, (SendVelocity, SendAttitude)):
            if newest_setpoint_only and a.time_boot_ms < newest_ms:
                dropped += 1
                continue
            flight.sent(a.time_boot_ms, dropped)  # as the adapter tells it of each setpoint that went out
            if answer is not None:
                flight.sent(a.time_boot_ms, answer_wall_s=answer(flight))
            dropped = 0
        if not kept():
            continue  # lost on the way to the vehicle
        res = vehicle.act(a)
        if res is not None and isinstance(a, SendCommand) and kept():
            flight.handle(tm.CommandAck(a.command, res), vehicle.sysid, vehicle.compid, now)


def config(**kw) -> FlightConfig:
    """A flight's configuration for these tests: speed-up 10, a 1 m take-off, 20 s of tracking."""
    return replace(FlightConfig(speedup=10.0, takeoff_alt_m=1.0, duration_s=20.0, ready_timeout_s=60.0), **kw)
