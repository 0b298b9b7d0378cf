"""What a flight needs to know, and how its vehicle-time timeouts become wall time."""

from __future__ import annotations

from dataclasses import dataclass

from apf_gcs.core.airframe import MultirotorParams
from apf_gcs.core.envelope import BatteryRule, WatchdogParams
from apf_gcs.core.fence import Fence
from apf_gcs.core.obstacles import AvoidParams, avoid_params_for
from apf_gcs.core.shapes import Obstacle
from apf_gcs.core.landing import LandingParams
from apf_gcs.core.law import LawParams, VehicleScales
from apf_gcs.core.learned import Policy
from apf_gcs.core.preview import PreviewParams
from apf_gcs.core.kinds import Airframe, EndAction, LawName, Output

WALL_FLOOR_S = 0.5  # no wall-clock timeout is shorter: a loaded machine stalls that long


def wall_timeout_s(vehicle_s: float, speedup: float) -> float:
    """A timeout given in vehicle seconds, as wall seconds at ``speedup``, never
    below WALL_FLOOR_S (or the vehicle time itself, if that is shorter)."""
    return max(vehicle_s / max(speedup, 1e-3), min(vehicle_s, WALL_FLOOR_S))


@dataclass(frozen=True)
class FlightConfig:
    """Everything the flight needs to know; times in vehicle seconds unless named _wall."""

    law: LawParams = LawParams()
    scales: VehicleScales = VehicleScales()
    law_name: LawName = LawName.PAPER  # paper (eqs. 11-20) | preview (core.preview)
    preview: PreviewParams = PreviewParams()
    output: Output = Output.VELOCITY  # velocity | attitude
    airframe: Airframe = Airframe.AUTO  # ardrone | multirotor | auto: see FlightConfig.airframe_for
    multirotor: MultirotorParams | None = None  # None: the defaults, with the law's own K_v
    bundled_sim: bool = False  # the vehicle is the bundled apf-sim AR Drone (auto airframe: ardrone)
    rate_hz: float = 20.0
    takeoff_alt_m: float = 0.5
    end_action: EndAction = EndAction.HOLD
    landing: LandingParams = LandingParams()  # --end land-on-target
    vehicle_sysid: int = 1
    vehicle_compid: int | None = None  # the autopilot's component; None: the first autopilot heartbeat's
    autopilot: str = "auto"  # auto | ardupilot | px4
    duration_s: float | None = None  # of tracking; None: the target's own, or until stopped
    speedup: float = 1.0  # the vehicle's time over wall time
    heartbeat_timeout_s: float = 10.0  # wall: no vehicle at all
    ready_timeout_s: float = 120.0  # boot, EKF, pre-arm, arming retries
    mode_timeout_s: float = 3.0  # a mode change to show in the HEARTBEAT
    link_timeout_s: float = 2.0  # no LOCAL_POSITION_NED or ATTITUDE for this long: link lost
    target_timeout_s: float = 1.0
    target_lost_end_s: float = 10.0
    pose_timeout_s: float = 0.5  # --vehicle-pose: no sample this long in flight is a lost pose (the vehicle lands)
    # --vehicle-pose: the estimate within pose_agree_m of the pose for pose_agree_s before arming (the EKF took it);
    # in flight, apart that long brakes, and pose_recover_s more lands (flight/estimate_watch.py)
    pose_agree_m: float = 0.5
    pose_agree_s: float = 0.5
    pose_recover_s: float = 2.0
    pose_max_delay_s: float = 0.25  # --vehicle-pose: a pose later than this behind the estimate lands (vehicle s)
    jump_quiet_s: float = 2.0  # vehicle s braked after a jump of the estimate
    prestream_s: float = 1.0  # PX4: setpoints streamed before OFFBOARD is asked for
    policy: Policy | None = None  # --law learned:MODEL: the policy that flies, law_name its teacher and net
    signed: bool = False  # apf-gcs signs its frames (--signing-key; the bundled simulator's link always)
    command_attempts: int = 6  # sends of one command before giving up (timeouts grow 1.5x); before
    # take-off: until ready_timeout_s
    fence: Fence | None = None  # about the take-off point; the target is kept inside it
    obstacles: tuple[Obstacle, ...] = ()  # the mission's, in the flight's local ENU frame (core.obstacles)
    avoid: AvoidParams | None = None  # their field and filter; None: the vehicle's own (avoid_params_for)
    avoid_gains: dict | None = None  # the mission's ``avoidance`` overrides of the field's gains
    velocity_blend_s: float = 0.3  # core.airframe.VelocityBlend's tau (0: the reported velocity as it is)
    # the envelope (core.envelope): the fence held against the vehicle too, the divergence watchdog, the
    # battery; what a breach or a divergence then does (hold, land, rtl)
    vehicle_fence: bool = True
    fence_margin_m: float = 1.0
    watchdog: WatchdogParams | None = WatchdogParams()
    battery: BatteryRule = BatteryRule()
    fence_action: str = "hold"
    # the speed limit on every setpoint (core.limits; flight/stream.py's speed_limits): None each, the vehicle's own
    max_speed_m_s: float | None = None  # horizontal
    max_vertical_m_s: float | None = None  # up and down
    max_accel_m_s2: float | None = None  # of the horizontal command
    indoor: bool = False  # on --vehicle-pose: the limits no faster than an indoor flight's
    # the schedule's bounds (flight/schedule.py): the fraction of control periods late, the longest gap between
    # setpoints (vehicle s; None: the autopilot's own setpoint timeout, as read), the largest share of slow answers
    # in any of its windows
    max_late: float = 0.2
    max_gap_s: float | None = None
    max_slow: float = 0.15
    # attitude output's failsafe (phases/failsafes.py): the autopilot's setpoint timeout at most this (vehicle s,
    # times the speed-up above 1), set to it with --set-failsafe-params
    failsafe_timeout_s: float = 0.5
    set_failsafe_params: bool = False
    choice: str = ""  # the first line of a flight: which law and output, and why

    def wall(self, vehicle_s: float) -> float:
        """A vehicle-time span as a wall timeout at this flight's speed-up."""
        return wall_timeout_s(vehicle_s, self.speedup)

    def failsafe_bound_s(self, fails_safe: bool) -> float:
        """The longest setpoint timeout attitude output flies on, vehicle s. It bounds how long a stall of this
        process leaves the vehicle tilted, and at a speed-up N a wall second of stall is N vehicle seconds: so a
        timeout that only levels the vehicle (ArduCopter's GUID_TIMEOUT) is held to --failsafe-timeout of
        vehicle time at any speed-up. One that is the autopilot's failsafe (PX4's COM_OF_LOSS_T, a mode change
        that ends the flight) is --failsafe-timeout of wall time, N times that in vehicle seconds, as PX4's
        own start-up scripts scale it: a loaded machine's stall is wall time, and no failure of the vehicle."""
        return self.failsafe_timeout_s * (max(1.0, self.speedup) if fails_safe else 1.0)

    @property
    def avoid_params(self) -> AvoidParams:
        """The obstacles' field and filter: as configured, or the stopping of this vehicle (the bundled AR
        Drone's, or a multirotor's under an autopilot)."""
        return self.avoid or avoid_params_for("ardrone" if self.bundled_sim else "multirotor", self.avoid_gains)

    @property
    def law_speed_limit_m_s(self) -> float | None:
        """The horizontal speed the law's own output allows (eqs. 17-18's |V_Cr| limit), where it has one:
        velocity output, and the paper's attitude mapping. The multirotor stage's V_C is not capped."""
        if self.output == Output.VELOCITY or self.airframe_for == Airframe.ARDRONE:
            return self.law.vcr_limit_m_s
        return None

    @property
    def airframe_for(self) -> Airframe:
        """The output stage of attitude output: as configured, or for "auto" the paper's for the
        bundled AR Drone and the multirotor's for anything else."""
        if self.airframe != Airframe.AUTO:
            return self.airframe
        return Airframe.ARDRONE if self.bundled_sim else Airframe.MULTIROTOR
