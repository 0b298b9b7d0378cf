"""Every option of ``apf-gcs`` (flying), ``apf-gcs simulate`` and ``apf-gcs tune``,
declared once, as frozen dataclasses (``core.options``): the command line,
``--params`` files, the configuration in ``summary.json`` and the reference
tables of the docs (``python -m apf_gcs.tools.config``) all come from them.

The groups (the law, the output stage, the fence, the disturbances) are shared
by the commands that have them, and turn themselves into the core's parameter
types (``LawParams``, ``PreviewParams``, ``Fence`` ...); a bad combination is a
one-line ConfigError.
"""

from __future__ import annotations

import argparse
import ipaddress
import math
from dataclasses import dataclass
from pathlib import Path

from apf_gcs.core.airframe import MultirotorParams, for_law
from apf_gcs.core.envelope import BatteryRule, WatchdogParams
from apf_gcs.core.landing import LandingParams
from apf_gcs.core.argtypes import (connection_string, in_range, mavlink_id, number, show_speedup, speedup_or_max,
                                   whole)
from apf_gcs.core.errors import ConfigError
from apf_gcs.core.fence import Fence
from apf_gcs.core.law import LawParams, VehicleScales
from apf_gcs.core.learned import Policy
from apf_gcs.core.models.simparams import default_params
from apf_gcs.core.options import Leaf, group, leaf_map, markdown_table, option
from apf_gcs.core.preview import LAWS, PreviewParams
from apf_gcs.flight.specs import MissionSpec, TargetSpec, parse_target

from .learn_options import DatasetOptions, TrainOptions, dask_option, dask_timeout_option, workers_option
from .limit_options import LimitOptions
from .pose_options import PoseOptions
from apf_gcs.core.kinds import MODE_ENDS, EndAction, LawName


def _sender(text: str) -> tuple[str, int | None]:
    """IP[:PORT]: the only sender a feed accepts."""
    host, port = text, None
    if text.count(":") == 1 or (text.startswith("[") and "]:" in text):
        host, _, p = text.rpartition(":")
        if not p.isdigit() or not 0 < int(p) <= 65535:
            raise argparse.ArgumentTypeError(f"expected IP or IP:PORT, got {text!r}")
        port = int(p)
    try:
        host = str(ipaddress.ip_address(host.strip("[]")))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an IP address (as datagrams show it), IP or IP:PORT, "
                                         f"got {text!r}") from None
    return host, port


def _show_sender(v: tuple[str, int | None]) -> str:
    host = f"[{v[0]}]" if ":" in v[0] and v[1] is not None else v[0]
    return host if v[1] is None else f"{host}:{v[1]}"


def _sim_param(text: str) -> str:
    """NAME=VALUE for the bundled apf-sim, checked against its own table."""
    name, sep, value = text.partition("=")
    params = default_params()
    if not sep or name not in params:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE with NAME one of {', '.join(params)}, got {text!r}")
    v = number(minimum=None)(value) if value else math.nan
    if not params[name].lo <= v <= params[name].hi:
        raise argparse.ArgumentTypeError(f"{name} must be in {params[name].lo:g}..{params[name].hi:g}, got {value!r}")
    return f"{name}={v!r}"


def _connection(text: str) -> str:
    try:
        return connection_string(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _law(text: str) -> str:
    """paper, preview, or learned:MODEL (a file that is there)."""
    if text in LAWS:
        return text
    if text.startswith("learned:") and Path(text.split(":", 1)[1]).is_file():
        return text
    if text.startswith("learned:"):
        raise argparse.ArgumentTypeError(f"no policy file {text.split(':', 1)[1]!r}")
    raise argparse.ArgumentTypeError(f"not paper, preview or learned:MODEL: {text!r}")


def _params_of(cls, **values):
    """One of the core's parameter types; a bad value is a one-line ConfigError."""
    try:
        return cls(**values)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


# --- groups shared by the commands --------------------------------------------------------
@dataclass(frozen=True)
class LawOptions:
    """The tracking law (Kownacki 2024, eqs. 11-20), or the preview law built on it."""

    law: str | None = option("--law", None, "the tracking law: paper (eqs. 11-20), preview (the paper's field "
                             "closed on the measured velocity, the target's acceleration fed forward, a mission "
                             "target looked ahead: docs/laws.md) or learned:MODEL (a policy of apf-gcs train, its "
                             "teacher law behind it as its net: docs/learning.md)", parse=_law,
                             default_doc="flying: preview on a vehicle of --connect, paper on the bundled AR Drone "
                                         "(and with --paper); simulate and tune: paper")
    lookahead_s: float = option("--lookahead", 0.8, "preview law: half-width of the window a mission target is "
                                "seen through horizontally (0: none; the vertical axis's is 1.5 s; a feed is never "
                                "looked ahead)", parse=in_range(0.0, 10.0, "s"), unit="s")
    v_max_m_s: float = option("--v-max", 3.78, "saturation of the gradient's length, eq. 13", parse=number(),
                              unit="m/s")
    dead_zone_m: float = option("--dead-zone", 0.0, "dead-zone radius R ('inf' allowed)",
                                parse=number(allow_inf=True), unit="m")
    k_yaw: float = option("--k-yaw", 1.0, "k_psi of eq. 20", parse=number())
    k_vh: float = option("--k-vh", 1.0, "k_Vh of eq. 19", parse=number())
    vcr_limit_m_s: float = option("--vcr-limit", 1.0, "upper limit of |V_Cr(x,y)|, eqs. 17-18", parse=number(),
                                  unit="m/s")
    min_course_speed_m_s: float = option("--min-course-speed", 0.0, "below this horizontal |V_C| the yaw command "
                                         "is zero (0: the paper)", parse=number(), unit="m/s")
    pitch_speed_m_s: float = option("--pitch-speed", 3.78, "speed of a full pitch command, eq. 18", parse=number(),
                                    unit="m/s")
    roll_speed_m_s: float = option("--roll-speed", 2.88, "speed of a full roll command, eq. 17", parse=number(),
                                   unit="m/s")

    def name(self, default: str = "paper") -> str:
        """The APF law flown: as given, or ``default``; under a learned policy, its teacher."""
        if self.law is not None and self.law.startswith("learned:"):
            policy = self.policy()
            assert policy is not None
            return policy.teacher
        return self.law or default

    def policy(self) -> Policy | None:
        """The learned policy of ``learned:MODEL`` (None: the law alone); a bad file is a one-line error."""
        if self.law is None or not self.law.startswith("learned:"):
            return None
        try:
            return Policy.read(Path(self.law.split(":", 1)[1]))
        except (OSError, ValueError) as exc:
            raise ConfigError(f"--law {self.law}: {exc}") from None

    def params(self) -> LawParams:
        return _params_of(LawParams, v_max_m_s=self.v_max_m_s, dead_zone_m=self.dead_zone_m, k_yaw=self.k_yaw,
                          k_vh=self.k_vh, vcr_limit_m_s=self.vcr_limit_m_s,
                          min_course_speed_m_s=self.min_course_speed_m_s)

    def scales(self) -> VehicleScales:
        return _params_of(VehicleScales, pitch_speed_m_s=self.pitch_speed_m_s, roll_speed_m_s=self.roll_speed_m_s)


@dataclass(frozen=True)
class StageOptions:
    """What turns the law's V_C into attitude setpoints on a multirotor."""

    k_v_1_s: float | None = option("--k-v", None, "gain of the velocity loop: the multirotor stage's, and the "
                                   "preview law's AR Drone stage's", parse=number(), unit="1/s",
                                   default_doc="3 with the paper law (its feed-forward is the derivative of V_C), "
                                               "4.5 with the preview law")
    tilt_max_deg: float = option("--tilt-max", 20.0, "multirotor: the tilt limit", parse=in_range(1.0, 45.0, "deg"),
                                 unit="deg")

    def k_v(self, law: str) -> float:
        """The velocity loop's gain: as given, or the law's own default."""
        return self.k_v_1_s if self.k_v_1_s is not None else for_law(law, PreviewParams()).k_v_1_s

    def multirotor(self, law: str) -> MultirotorParams:
        return _params_of(MultirotorParams, k_v_1_s=self.k_v(law), tilt_max_deg=self.tilt_max_deg)

    def preview(self, law: LawOptions, name: str) -> PreviewParams:
        """The preview law's parameters, for the law ``name`` flown (its K_v default)."""
        return _params_of(PreviewParams, lookahead_s=law.lookahead_s, k_v_1_s=self.k_v(name))


@dataclass(frozen=True)
class FenceOptions:
    fence_radius_m: float = option("--fence-radius", 50.0, "the fence: a cylinder of this radius about home (the "
                                   "take-off point); the target is tracked at its edge when outside",
                                   parse=number(minimum=0.1), unit="m")
    fence_alt_min_m: float = option("--fence-alt-min", 0.2, "the fence's floor", parse=number(minimum=None),
                                    unit="m")
    fence_alt_max_m: float = option("--fence-alt-max", 30.0, "the fence's ceiling", parse=number(minimum=None),
                                    unit="m")

    def fence(self) -> Fence:
        return _params_of(Fence, radius_m=self.fence_radius_m, alt_min_m=self.fence_alt_min_m,
                          alt_max_m=self.fence_alt_max_m)


@dataclass(frozen=True)
class EnvelopeOptions:
    """The safety envelope in flight (docs/safety.md)."""

    fence_action: str = option("--fence-action", "hold", "what a breach of the fence by the vehicle (or a predicted "
                               "one), or a divergence, does once the track is stopped: hold (ArduPilot's BRAKE, PX4's "
                               "AUTO.LOITER), land (LAND) or rtl (RTL), the autopilot's own modes",
                               choices=tuple(MODE_ENDS))
    fence_margin_m: float = option("--fence-margin", 1.0, "how far beyond the fence the vehicle (or its stopping "
                                   "point) may be before it is a breach", parse=number(), unit="m")
    max_error_m: float = option("--max-error", 5.0, "the divergence watchdog: an error to the tracked point above "
                                "this, not closing, for --max-error-s ends the track (as does a gap growing by more "
                                "than 0.3 m/s for 3 s while the law is saturated); 0 turns the watchdog off",
                                parse=number(), unit="m")
    max_error_s: float = option("--max-error-s", 5.0, "how long the error may stay above --max-error",
                                parse=number(), unit="s")
    battery_warn_pct: float = option("--battery-warn", 30.0, "below this charge, a warning (once)",
                                     parse=in_range(0.0, 100.0, "%"), unit="%")
    battery_land_pct: float = option("--battery-land", 15.0, "below this charge, the track ends and the vehicle "
                                     "lands (exit 9); a vehicle below it is not flown", parse=in_range(0.0, 100.0, "%"),
                                     unit="%")

    def watchdog(self) -> WatchdogParams | None:
        if self.max_error_m == 0:
            return None
        return _params_of(WatchdogParams, max_error_m=self.max_error_m, max_error_s=self.max_error_s)

    def battery(self) -> BatteryRule:
        return _params_of(BatteryRule, warn_pct=self.battery_warn_pct, land_pct=self.battery_land_pct)


@dataclass(frozen=True)
class LandingOptions:
    """A landing on the target (``--end land-on-target``: docs/landing.md)."""

    approach_m: float = option("--land-approach-alt", 1.5, "the height above the pad that the vehicle tracks it at "
                               "before the landing, and climbs back to after an abort", parse=number(minimum=0.5),
                               unit="m")
    pad_radius_m: float = option("--pad-radius", 0.5, "the pad's (the deck's) radius: a descent below the commit "
                                 "height aborts beyond three quarters of it", parse=number(minimum=0.05), unit="m")
    attempts: int = option("--land-attempts", 3, "descents in all before the landing is given up (exit 10, hold)",
                           parse=lambda text: whole(1, 20, text))
    descent_m_s: float = option("--descent-speed", 0.5, "the descent's speed above the commit height (0.3 m/s "
                                "below it)", parse=in_range(0.1, 2.0, "m/s"), unit="m/s")

    def params(self) -> LandingParams:
        return _params_of(LandingParams, approach_m=self.approach_m, pad_radius_m=self.pad_radius_m,
                          attempts=int(self.attempts), descent_m_s=self.descent_m_s)


@dataclass(frozen=True)
class DisturbanceOptions:
    wind_m_s: float = option("--wind", 0.0, "a steady wind", parse=number(), unit="m/s")
    wind_from_deg: float = option("--wind-from", 0.0, "where the wind blows from, clockwise from north",
                                  parse=in_range(0.0, 360.0, "deg"), unit="deg")
    gust_m_s: float = option("--gust", 0.0, "gusts: the std of a 2 s Gauss-Markov process (a third of it "
                             "vertical)", parse=number(), unit="m/s")
    target_noise_m: float = option("--target-noise", 0.0, "the target is a measured feed: this std of noise per "
                                   "axis on its position, its velocity estimated (the preview law then looks "
                                   "nowhere ahead)", parse=number(), unit="m")
    telemetry_loss: float = option("--telemetry-loss", 0.0, "the fraction of control periods without telemetry "
                                   "(the last command held)", parse=in_range(0.0, 0.9))
    disturbance_seed: int = option("--disturbance-seed", 0, "seed of the gusts, noise and loss",
                                   parse=lambda text: int(in_range(0, 2 ** 32 - 1)(text)))

    def disturbances(self):
        from .offline import Disturbances

        return _params_of(Disturbances, wind_m_s=self.wind_m_s, wind_from_deg=self.wind_from_deg,
                          gust_m_s=self.gust_m_s, target_noise_m=self.target_noise_m,
                          telemetry_loss=self.telemetry_loss, seed=int(self.disturbance_seed))


def _output(default_doc: str):
    return option("--output", None, "velocity: SET_POSITION_TARGET_LOCAL_NED; attitude: SET_ATTITUDE_TARGET "
                  "(offline: the law's four commands drive the model)", choices=("velocity", "attitude"),
                  default_doc=default_doc)


def _airframe():
    return option("--airframe", "auto", "what turns the law's V_C into attitude setpoints: ardrone (the paper's eqs. "
                  "17-20: a tilt is a speed) or multirotor (a velocity loop on the measured velocity)",
                  choices=("auto", "ardrone", "multirotor"),
                  default_doc="auto: ardrone for the bundled AR Drone (and the AR Drone model), multirotor for any "
                              "other vehicle (and the rigid-body model)")


def _figure_format():
    return option("--format", "png", "the figure's file format", choices=("png", "svg", "pdf"))


def _view(what: str):
    return option("--view", "none", f"watch {what} in Rerun's viewer: web (served from this machine, the URL "
                  "printed) or native (Rerun's own window); every log folder gets flight.rrd either way (pip "
                  "install 'apf-gcs[view]')", choices=("none", "web", "native"))


def _view_bind():
    return option("--view-bind", "127.0.0.1", "the address --view web serves on (0.0.0.0: every one)")


def _json():
    return option("--json", False, "print the summary as one JSON object at the end", switch=True)


# --- apf-gcs: a flight ---------------------------------------------------------------------
@dataclass(frozen=True)
class FlyOptions:
    """``apf-gcs [--connect URL] --mission FILE ...``: a flight."""

    connect: str | None = option("--connect", None, "the vehicle's connection string, pymavlink's "
                                 "(udpin:HOST:PORT, tcp:HOST:PORT, /dev/ttyACM0,115200) or MAVSDK's (udp://:14540)",
                                 parse=_connection, default_doc="the bundled apf-sim, started on a free loopback port")
    mission: Path | None = option("--mission", None, "mission YAML: the virtual target and its timeline", parse=Path)
    target: TargetSpec = option("--target", MissionSpec(), "mission, lps:HOST:PORT (a UDP position feed), "
                                "mocap:TYPE:HOST:BODY (a motion-capture body: docs/indoors.md) or "
                                "mavlink:SYSID", parse=parse_target, show=str, default_doc="mission")
    signing_key: str | None = option("--signing-key", None, "MAVLink 2 signing key: FILE (32 raw bytes or 64 hex "
                                     "digits) or passphrase:TEXT; unsigned and badly signed frames are then dropped",
                                     default_doc="none (the bundled sim: a fresh key for each flight)")
    forward_to: tuple[str, ...] = option("--out", (), "a ground station to forward the flight to, repeatable: "
                                         "everything the vehicle sends is copied to it, and what it sends goes to "
                                         "the vehicle (udpout:127.0.0.1:14550 for QGroundControl)", parse=_connection,
                                         repeatable=True, default_doc="none")
    lps_from: tuple[str, int | None] | None = option("--lps-from", None, "accept the LPS feed only from this sender, "
                                                     "IP or IP:PORT", parse=_sender, show=_show_sender,
                                                     default_doc="the first sender heard, until it is silent for "
                                                                 "--target-timeout")
    target_message: str = option("--target-message", "auto", "what a MAVLink target is followed from",
                                 choices=("auto", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "FOLLOW_TARGET"))
    speedup: float = option("--speedup", 1.0, "bundled sim: at most this many times faster, in lockstep (max: as "
                            "fast as the cores allow); with --connect: the vehicle's own speed-up (SITL), for "
                            "timeouts", parse=speedup_or_max, show=show_speedup)
    lockstep: bool = option("--lockstep", False, "with --connect to an apf-sim --lockstep: answer its steps and fly "
                            "on its clock, as with the bundled one (never with an autopilot)", switch=True)
    autopilot: str = option("--autopilot", "auto", "the vehicle's autopilot (auto: from its HEARTBEAT; another "
                            "autopilot is an error)", choices=("auto", "ardupilot", "px4"))
    output: str | None = _output("attitude on a vehicle of --connect, velocity on the bundled AR Drone (and with "
                                  "--paper)")
    paper: bool = option("--paper", False, "the paper's configuration on any vehicle: its law (eqs. 11-20) in "
                         "velocity output, as the bundled AR Drone flies by default", switch=True)
    airframe: str = _airframe()
    rate_hz: float = option("--rate", 20.0, "control rate", parse=in_range(10.0, 100.0, "Hz"), unit="Hz")
    takeoff_alt_m: float | None = option("--takeoff-alt", None, "take-off altitude", parse=number(minimum=0.2),
                                         unit="m", default_doc="the target's start altitude (+ --alt-offset), at "
                                                               "least 0.3")
    alt_offset_m: float = option("--alt-offset", 0.0, "lift the target (of any kind) and the take-off (PX4's height "
                                 "estimate wanders: fly its missions 2.5 m up)", parse=number(minimum=None), unit="m")
    end_action: str = option("--end", "hold", "at the end: hold (ArduPilot's BRAKE, which holds without a pilot's "
                             "sticks; PX4's AUTO.LOITER), land (until disarmed), rtl (the autopilot's return to "
                             "launch: RTL, AUTO.RTL; done once the mode is shown) or land-on-target (descend onto "
                             "the moving target, the pad, and touch down on it: docs/landing.md)",
                             choices=tuple(EndAction))
    vehicle_sysid: int = option("--sysid", 1, "the vehicle's system id", parse=mavlink_id)
    vehicle_compid: int | None = option("--target-compid", None, "the autopilot's component id", parse=mavlink_id,
                                        default_doc="the first component whose HEARTBEAT is an autopilot's")
    target_sysid: int | None = option("--target-sysid", None, "a MAVLink target's system id (as --target "
                                      "mavlink:N)", parse=mavlink_id)
    duration_s: float | None = option("--duration", None, "tracking time, in vehicle seconds", parse=number(),
                                      unit="s", default_doc="the mission's duration_s")
    heartbeat_timeout_s: float = option("--heartbeat-timeout", 10.0, "wall seconds to wait for the vehicle's first "
                                        "HEARTBEAT", parse=number(), unit="s")
    ready_timeout_s: float = option("--ready-timeout", 120.0, "vehicle seconds for boot, EKF and pre-arm before "
                                    "giving up (exit 4)", parse=number(minimum=1.0), unit="s")
    target_timeout_s: float = option("--target-timeout", 1.0, "without a fresh target sample this long, hold",
                                     parse=number(), unit="s")
    target_lost_end_s: float = option("--target-lost-end", 10.0, "a target lost this long ends the flight (exit 6)",
                                      parse=number(), unit="s")
    metrics_from_s: float | None = option("--metrics-from", None, "the summary's metrics from this tracking time on",
                                          parse=number(), unit="s", default_doc="the mission's start_delay_s, or 0")
    log_dir: Path | None = option("--log-dir", None, "where the .tlog, CSV, PNG and summary go", parse=Path,
                                  default_doc="runs/<name>-<time>")
    sim_param: tuple[str, ...] = option("--sim-param", (), "a bundled-sim parameter NAME=VALUE (wind, noise, "
                                        "start-up timings), repeatable", parse=_sim_param, repeatable=True)
    figure_format: str = _figure_format()
    view: str = _view("the flight live")
    view_bind: str = _view_bind()
    no_record: bool = option("--no-record", False, "no flight.rrd or flight.mcap in the log folder (with the view "
                             "extra installed, every flight writes them)", switch=True)
    check: bool = option("--check", False, "connect, print what is ready and what is not (pre-arm, estimator, mode, "
                         "failsafe parameters) and exit 0 if ready, else 4; never arms or changes a mode", switch=True)
    json: bool = _json()
    quiet: bool = option("--quiet", False, "no live status line, no notes (warnings still show)", switch=True)
    velocity_blend_s: float = option("--velocity-blend", 0.3, "the velocity loops close on the reported velocity "
                                     "plus its drift from the position estimate's rate, low-passed over this time "
                                     "(0: the reported velocity as it is; PX4's SIH velocity drifts 0.2 m/s off its "
                                     "position's rate)", parse=in_range(0.0, 10.0, "s"), unit="s")
    stage: StageOptions = group(StageOptions, "attitude output stage (--airframe multirotor)")
    fence: FenceOptions = group(FenceOptions, "the fence")
    envelope: EnvelopeOptions = group(EnvelopeOptions, "the safety envelope")
    limits: LimitOptions = group(LimitOptions, "the speed limit and the schedule")
    landing: LandingOptions = group(LandingOptions, "landing on the target")
    pose: PoseOptions = group(PoseOptions, "the vehicle's own pose (no GPS)")
    law: LawOptions = group(LawOptions, "tracking law (Kownacki 2024)")

    def law_and_output(self) -> tuple[str, str, str]:
        """(law, output, why): as given, or the defaults for this vehicle. The bundled AR Drone flies the
        paper's law in velocity output, as does --paper; any other vehicle the preview law in attitude
        output (docs/real-vehicles.md measures the pairs)."""
        if self.paper and self.law.law is not None and self.law.law != LawName.PAPER:
            raise ConfigError(f"--paper flies the paper's law: give --paper or --law {self.law.law}, not both")
        paper = self.paper or not self.connect
        law = self.law.name("paper" if paper else "preview")
        output = self.output or ("velocity" if paper else "attitude")
        given = [w for w, v in (("--law", self.law.law), ("--output", self.output)) if v is not None]
        why = ("as given (" + ", ".join(given) + ")" if len(given) == 2 else
               "the paper's configuration (--paper)" if self.paper else
               "the defaults for the bundled AR Drone" if not self.connect else
               "the defaults for a real vehicle (--paper: the paper's law in velocity output)")
        if given and len(given) < 2:
            why += f"; {given[0]} as given"
        return law, output, why


# --- apf-gcs simulate and tune -------------------------------------------------------------
@dataclass(frozen=True)
class OfflineOptions:
    """What an offline run of a mission takes (``simulate``, ``tune``)."""

    mission: Path | None = option(None, None, "mission YAML file, or a packaged mission's name (apf-gcs missions)",
                                  parse=Path)
    output: str | None = _output("attitude (the paper's)")
    airframe: str = _airframe()
    model: str = option("--model", "ardrone", "the offline vehicle: the paper's identified AR Drone 2.0 model, or a "
                        "1.5 kg rigid-body multirotor (the paper's eqs. 1-10)", choices=("ardrone", "rigid-body"))
    control_period_s: float = option("--control-period", 0.05, "control period", parse=number(minimum=0.001),
                                     unit="s")
    model_step_s: float = option("--model-step", 0.01, "model step", parse=number(minimum=0.0001), unit="s")
    out: Path | None = option("--out", None, "output folder", parse=Path, default_doc="runs/simulate-<mission>")
    figure_format: str = _figure_format()
    json: bool = _json()
    stage: StageOptions = group(StageOptions, "attitude output stage (--airframe multirotor)")
    fence: FenceOptions = group(FenceOptions, "the fence")
    disturbances: DisturbanceOptions = group(DisturbanceOptions, "disturbances (offline)")
    law: LawOptions = group(LawOptions, "tracking law (Kownacki 2024)")


@dataclass(frozen=True)
class SimulateOptions(OfflineOptions):
    """``apf-gcs simulate MISSION``: one offline run, or a landing on the mission's point."""

    end_action: str = option("--end", "none", "land-on-target: track the mission's point (the pad, which carries "
                             "what touches down on it) for --land-after, then land on it, with the rigid-body "
                             "model and the flight's landing (docs/landing.md); exit 10 if it does not land. "
                             "none, hold and land (a flight's ends, as its params file has them): the mission "
                             "to its end", choices=("none", *EndAction))
    land_after_s: float = option("--land-after", 20.0, "with --end land-on-target: the track before the landing",
                                 parse=number(), unit="s")
    pad_latency_s: float = option("--pad-latency", 0.0, "with --end land-on-target: how late the pad's samples "
                                  "arrive (a feed's latency; the pad is then a feed sampled at 20 Hz, its noise "
                                  "--target-noise)", parse=in_range(0.0, 2.0, "s"), unit="s")
    landing: LandingOptions = group(LandingOptions, "landing on the target")
    ignore_obstacles: bool = option("--ignore-obstacles", False, "fly as if the mission had no obstacles (a "
                                    "comparison; they are still drawn)", switch=True)
    view: str = _view("the run, once flown,")
    view_bind: str = _view_bind()


@dataclass(frozen=True)
class TuneOptions(OfflineOptions):
    """``apf-gcs tune MISSION``: the law's parameters that minimise a metric offline."""

    metric: str = option("--metric", "rms", "what to minimise: rms or p95 of the 3-D error, or peak horizontal "
                         "error", choices=("peak", "p95", "rms"))
    search: str = option("--search", "random", "the first stage", choices=("random", "grid"))
    samples: int = option("--samples", 64, "points of the search", parse=lambda t: whole(1, 100_000, t))
    refine: int = option("--refine", 30, "Nelder-Mead evaluations from the search's best point (0: none)",
                         parse=lambda t: whole(0, 10_000, t))
    seeds: int = option("--seeds", 1, "Monte Carlo seeds per point, averaged: N disturbance seeds from "
                        "--disturbance-seed (more is useful with --gust, --target-noise or --telemetry-loss)",
                        parse=lambda t: whole(1, 1000, t))
    seed: int = option("--seed", 0, "of the random search", parse=lambda t: whole(0, 2 ** 32 - 1, t))
    workers: int | None = workers_option()
    dask: str | None = dask_option()
    dask_timeout_s: float = dask_timeout_option()


@dataclass(frozen=True)
class PaperOptions:
    """``apf-gcs paper OUTDIR``: the analogues of the paper's Figures 6-25 and their metrics."""

    outdir: Path | None = option(None, None, "the folder for the figures and metrics.md", parse=Path)
    figure_format: str = option("--format", "png", "the figures' file format", choices=("png", "svg", "pdf"))


COMMANDS = {"apf-gcs": FlyOptions, "apf-gcs simulate": SimulateOptions, "apf-gcs tune": TuneOptions,
            "apf-gcs paper": PaperOptions, "apf-gcs dataset": DatasetOptions, "apf-gcs train": TrainOptions}


def elsewhere(cls: type) -> dict[str, Leaf]:
    """The leaves of the other commands (a params file's keys of theirs are ignored with a note)."""
    own = leaf_map(cls)
    return {k: leaf for other in COMMANDS.values() if other is not cls
            for k, leaf in leaf_map(other).items() if k not in own}


def reference() -> str:
    """The options of every command, as the reference's tables (docs/reference.md)."""
    return "\n\n".join(f"### `{name}`\n\n{markdown_table(cls)}" for name, cls in COMMANDS.items())


if __name__ == "__main__":
    print(reference())
