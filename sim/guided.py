"""What the simulated vehicle's own controller is doing: the GUIDED setpoint it
obeys (velocity, position, attitude), the take-off, the landing, or a hold at a
point, and the four normalised commands that fly it through the body's velocity
loop (``core.models.onboard`` for the AR Drone, a multirotor loop for the rigid
body). ENU and FLU signs throughout.
"""

from __future__ import annotations

import math

from apf_gcs.core.models import onboard


class Guided:
    """The controller's state: what it flies (``kind``) and with what."""

    def __init__(self) -> None:
        self.kind = "hold"  # hold | velocity | position | attitude | takeoff | land
        self.sp_time_s = -math.inf  # when the newest setpoint came
        self.hold_enu_m = (0.0, 0.0, 0.0)
        self.hold_yaw_rad = 0.0
        self.vel_enu = (0.0, 0.0, 0.0)
        self.yaw_target: float | None = None
        self.yaw_rate = 0.0
        self.att = (0.0, 0.0, 0.0)  # roll_cmd, pitch_cmd, vertical_cmd
        self.integral = onboard.NO_INTEGRAL  # the velocity loop's integral (east, north), m

    def hold(self, position_enu_m, yaw_enu_rad: float) -> None:
        """Hold here, at this heading."""
        self.kind = "hold"
        self.hold_enu_m = tuple(position_enu_m)
        self.hold_yaw_rad = yaw_enu_rad

    def velocity(self, t_s: float, v_enu_m_s, yaw_target: float | None, yaw_rate: float) -> None:
        self.kind, self.sp_time_s = "velocity", t_s
        self.vel_enu, self.yaw_target, self.yaw_rate = tuple(v_enu_m_s), yaw_target, yaw_rate

    def position(self, t_s: float, p_enu_m, yaw_enu_rad: float) -> None:
        self.kind, self.sp_time_s = "position", t_s
        self.hold_enu_m, self.hold_yaw_rad = tuple(p_enu_m), yaw_enu_rad

    def attitude(self, t_s: float, roll_cmd: float, pitch_cmd: float, climb_cmd: float, yaw_target: float | None,
                 yaw_rate: float) -> None:
        self.kind, self.sp_time_s = "attitude", t_s
        self.att, self.yaw_target, self.yaw_rate = (roll_cmd, pitch_cmd, climb_cmd), yaw_target, yaw_rate

    def takeoff(self, to_enu_m) -> None:
        self.kind, self.hold_enu_m = "takeoff", tuple(to_enu_m)

    def land(self) -> None:
        self.kind = "land"

    def rtl(self, via_enu_m) -> None:
        """Return: to above home at ``via_enu_m``'s altitude, then land."""
        self.kind, self.hold_enu_m = "rtl", tuple(via_enu_m)

    @property
    def streamed(self) -> bool:
        """Is it flying a stream of setpoints (what a setpoint timeout stops)?"""
        return self.kind in ("velocity", "attitude", "position")

    def commands(self, vehicle, kind: str) -> tuple[float, float, float, float]:
        """The four commands for this step of ``vehicle`` flying ``kind`` (hold outside GUIDED and LAND)."""
        yaw, g = vehicle.yaw_enu_rad, vehicle.gains()
        if kind == "velocity":
            rate = self.yaw_rate if self.yaw_target is None else onboard.yaw_rate_toward(self.yaw_target, yaw, g)
            return self.fly_velocity(vehicle, self.vel_enu, rate)
        if kind == "attitude":
            rate = self.yaw_rate
            if self.yaw_target is not None:
                rate += onboard.yaw_rate_toward(self.yaw_target, yaw, g)
            roll, pitch, climb = self.att
            climb = vehicle.climb_command(climb)
            yaw_cmd = rate / g.yaw_rate_per_cmd_rad_s
            roll, pitch, yaw_cmd, climb = (max(-1.0, min(1.0, c)) for c in (roll, pitch, yaw_cmd, climb))
            return roll, pitch, yaw_cmd, climb
        if kind == "rtl":
            x, y, z = self.hold_enu_m
            p = vehicle.position_enu_m
            if math.hypot(x - p[0], y - p[1]) > 0.3:  # home first, at the return altitude, then down
                v = onboard.toward_position(self.hold_enu_m, p, g)
                return self.fly_velocity(vehicle, v, 0.0)
            kind = "land"
        if kind == "land":
            x, y, _ = self.hold_enu_m
            v = onboard.toward_position((x, y, 0.0), vehicle.position_enu_m, g)
            return self.fly_velocity(vehicle, (v[0], v[1], -vehicle.p("LAND_SPEED")), 0.0)
        # hold, position and take-off: fly to the point and keep the heading
        v = onboard.toward_position(self.hold_enu_m, vehicle.position_enu_m, g)
        return self.fly_velocity(vehicle, v, onboard.yaw_rate_toward(self.hold_yaw_rad, yaw, g))

    def fly_velocity(self, vehicle, v_enu, yaw_rate: float) -> tuple[float, float, float, float]:
        cmd, self.integral = vehicle.body.velocity_commands(v_enu, yaw_rate, vehicle.yaw_enu_rad, self.integral,
                                                            vehicle.dt_s, vehicle.gains())
        return cmd

    def reset_integral(self) -> None:
        self.integral = onboard.NO_INTEGRAL
