"""The simulated vehicle's parameters: names (at most 16 characters, as MAVLink's
PARAM_VALUE carries them), defaults, ranges and meanings.

apf-sim owns them (PARAM_REQUEST_READ, PARAM_SET, ``--param``); apf-gcs checks
its ``--sim-param`` flags against the same table before it starts the bundled
simulator, so a bad name or value is one line and exit 2, not a simulator that
dies at start.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class Param:
    value: float
    lo: float
    hi: float
    doc: str


def default_params() -> dict[str, Param]:
    """The simulator's settings, each a fresh object (a vehicle changes its own)."""
    return {
        "GUID_TIMEOUT": Param(3.0, 0.1, 60.0, "s without a setpoint before the vehicle stops and hovers"),
        "DISARM_DELAY": Param(10.0, 0.0, 127.0, "s armed on the ground before it disarms itself"),
        "LAND_SPEED": Param(0.5, 0.1, 0.885, "descent rate in LAND, m/s"),
        "LAND_DISARM_S": Param(2.0, 0.0, 30.0, "s after touchdown in LAND before disarming"),
        "WPNAV_SPEED": Param(100.0, 10.0, 370.0, "horizontal speed cap of hold, brake and take-off, cm/s (as "
                             "ArduCopter's; its GUIDED velocity setpoints are not capped by it, nor are these)"),
        "LOIT_SPEED": Param(1250.0, 20.0, 3500.0, "the fastest a pilot flies in LOITER, cm/s, as ArduCopter's (its "
                            "default): apf-gcs's speed limit defaults to it; the AR Drone's own top speed is 4.75 m/s"),
        "SIM_WIND_SPD": Param(0.0, 0.0, 10.0, "steady wind speed, m/s"),
        "SIM_WIND_DIR": Param(0.0, 0.0, 360.0, "direction the wind blows from, deg clockwise from north"),
        "SIM_WIND_GUST": Param(0.0, 0.0, 5.0, "gust strength (std of a 2 s Gauss-Markov process), m/s"),
        "SIM_POS_NOISE": Param(0.0, 0.0, 1.0, "position noise std, m"),
        "SIM_ATT_NOISE": Param(0.0, 0.0, 0.2, "attitude noise std, rad"),
        "SIM_EKF_RESETS": Param(0.0, 0.0, 255.0, "PX4: its estimator's reset count, sent as ODOMETRY's reset_counter "
                                "(set it to step the counter, as EKF2 does at a reset)"),
        # start-up, as observed on the real autopilots (ArduCopter SITL 4.7, PX4 1.16 SIH)
        "SIM_BOOT_S": Param(1.5, 0.0, 60.0, "s in MAV_STATE_BOOT (ArduPilot; a mode set then reverts) or UNINIT"),
        "SIM_PREARM_S": Param(23.5, 0.0, 300.0, "s after boot until the pre-arm bit is set"),
        "SIM_EKF_S": Param(41.5, 0.0, 300.0, "s after boot until the EKF has a position (LOCAL_POSITION_NED flows)"),
        "SIM_GPS_ENABLE": Param(1.0, 0.0, 1.0, "0: no GPS: the estimator's position only from VISION_POSITION_"
                                "ESTIMATE or ODOMETRY (ArduPilot: after SET_GPS_GLOBAL_ORIGIN; sim/extnav.py)"),
        "SIM_EXTNAV_LOSS_S": Param(5.0, 0.1, 30.0, "without GPS: s without an external position before the "
                                   "estimate lapses (in the air: its EKF failsafe, LAND; ArduCopter SITL had not "
                                   "acted 2.6 s after its feed stopped)"),
        "COM_OF_LOSS_T": Param(1.0, 0.1, 60.0, "PX4: s without offboard setpoints before the failsafe (POSCTL)"),
        "SIM_SPOOLUP_S": Param(1.0, 0.0, 10.0, "PX4: s after arming before the motors climb (COM_SPOOLUP_TIME)"),
        "SIM_TKO_RAMP_S": Param(3.0, 0.0, 10.0, "PX4: s over which a take-off climb ramps up (MPC_TKO_RAMP_T)"),
        "SIM_BATT_DRAIN_S": Param(0.0, 0.0, 1e5, "s of armed time that drain the battery from 100 % to 0 (0: never)"),
        "SIM_RC_THR": Param(1000.0, 1000.0, 2000.0, "the pilot's throttle stick, RC3 PWM: LOITER and POSHOLD fly its "
                            "climb rate (1500 +- 100 holds); ArduCopter SITL's rests at 1000, so they descend"),
        "PILOT_SPD_M_S": Param(2.5, 0.1, 5.0, "the stick's largest climb or descent rate (PILOT_SPEED_UP), m/s"),
        "RTL_ALT_M": Param(3.0, 0.0, 100.0, "RTL: the altitude it returns home at (at least the current one), m"),
        # a moving landing platform, as ArduPilot SITL's ship simulator (its SIM_SHIP_*; sim/ship.py)
        "SIM_SHIP_ENABLE": Param(0.0, 0.0, 1.0, "1: a ship sails from home, with a beacon and a deck"),
        "SIM_SHIP_SPEED": Param(3.0, 0.0, 20.0, "the ship's speed (it accelerates at most 3 m/s^2), m/s"),
        "SIM_SHIP_PSIZE": Param(1000.0, 1.0, 1e5, "the diameter of the circle it sails (clockwise from north), m"),
        "SIM_SHIP_SYSID": Param(17.0, 1.0, 255.0, "the beacon's system id (its component: 34, MAV_COMP_ID_USER10)"),
        "SIM_SHIP_DSIZE": Param(10.0, 0.05, 100.0, "the deck's radius: a vehicle landed this close to the ship's "
                                "centre moves with it, m"),
    }


# PX4 SIH's start-up, as observed on PX4 1.16 (its README): UNINIT 1.3 s, ready to arm 4.4 s later
PX4_TIMINGS = {"SIM_BOOT_S": 1.3, "SIM_PREARM_S": 4.4, "SIM_EKF_S": 0.4}
