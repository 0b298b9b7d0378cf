"""One typed configuration: every option of ``apf-gcs`` (flying) and
``apf-gcs simulate`` defined once (name, type, unit, default, help), and from
that one table the command line, ``--params`` files, the configuration in
``summary.json`` and the README's option table.

A ``--params`` YAML file sets any option by its key (``v_max_m_s: 1.4``) or by
its flag's name (``v-max: 1.4``, ``end: land``); each value goes through the
option's own parser, and the command line wins. A key that belongs only to
the other command (``rate_hz`` in ``simulate``) is ignored with a note, so one
file serves both.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any


from apf_gcs.core.argtypes import OneLineParser, connection_string, in_range, number
from apf_gcs.core.errors import ConfigError
from apf_gcs.core.fence import Fence
from apf_gcs.core.law import LawParams, VehicleScales
from apf_gcs.core.preview import LAWS, PreviewParams
from apf_gcs.core.mission import parse_yaml, read_bounded

FLY, SIMULATE = "fly", "simulate"
BOTH = frozenset({FLY, SIMULATE})
MAX_PARAMS_BYTES = 1 << 20
# a summary.json given as --params reproduces the flight, not where it wrote or how it printed
NOT_FROM_SUMMARY = frozenset({"log_dir", "json", "quiet"})


def _sysid(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if not 1 <= value <= 255:
        raise argparse.ArgumentTypeError(f"must be in 1..255, got {value}")
    return value


def _target(text: str) -> tuple:
    """mission | lps:HOST:PORT | mavlink:SYSID"""
    kind, _, rest = text.partition(":")
    if kind == "mission" and not rest:
        return ("mission",)
    if kind == "lps":
        host, _, port = rest.rpartition(":")
        if not host or not port.isdigit() or not 0 <= int(port) <= 65535:
            raise argparse.ArgumentTypeError(f"expected lps:HOST:PORT, got {text!r}")
        return ("lps", host, int(port))
    if kind == "mavlink":
        return ("mavlink", _sysid(rest))
    raise argparse.ArgumentTypeError(f"expected mission, lps:HOST:PORT or mavlink:SYSID, got {text!r}")


def _sender(text: str) -> tuple[str, int | None]:
    """IP[:PORT]: the only sender a feed accepts."""
    import ipaddress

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


def _sim_param(text: str) -> str:
    """NAME=VALUE for the bundled apf-sim, checked against its own table."""
    from apf_gcs.core.models.simparams import default_params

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


def _text(text: str) -> str:
    return text


def _flag(_: str) -> bool:  # store_true options; the parser is never called on text
    return True


@dataclass(frozen=True)
class Option:
    key: str  # the one name: argparse dest, params-file key, summary key (unit-suffixed)
    flag: str
    parse: Callable[[str], Any]
    default: Any  # None: derived at run time, as ``default_doc`` says
    help: str
    unit: str = ""
    scopes: frozenset[str] = BOTH
    choices: tuple | None = None
    default_doc: str | None = None  # how a None default is derived
    group: str = "flight"
    repeatable: bool = False

    @property
    def is_flag(self) -> bool:
        return self.parse is _flag

    def default_text(self) -> str:
        if self.default_doc is not None:
            return self.default_doc
        if self.default is None or self.default is False:
            return ""
        return f"{self.default:g}" if isinstance(self.default, float) else str(self.default)


LAW = "tracking law (Kownacki 2024)"
DIST = "disturbances (offline)"
STAGE = "attitude output stage (--airframe multirotor)"
OPTIONS: tuple[Option, ...] = (
    Option("connect", "--connect", _connection, None, "the vehicle's connection string, pymavlink's (udpin:HOST:PORT, "
           "tcp:HOST:PORT, /dev/ttyACM0,115200) or MAVSDK's (udp://:14540)", scopes=frozenset({FLY}),
           default_doc="the bundled apf-sim, started on a free loopback port"),
    Option("mission", "--mission", Path, None, "mission YAML: the virtual target and its timeline",
           scopes=frozenset({FLY})),
    Option("target", "--target", _target, ("mission",), "mission, lps:HOST:PORT (a UDP position feed) or "
           "mavlink:SYSID", scopes=frozenset({FLY}), default_doc="mission"),
    Option("signing_key", "--signing-key", _text, None, "MAVLink 2 signing key: FILE (32 raw bytes or 64 hex "
           "digits) or passphrase:TEXT; unsigned and badly signed frames are then dropped",
           scopes=frozenset({FLY}), default_doc="none (the bundled sim: a fresh key for each flight)"),
    Option("forward_to", "--out", _connection, None, "a ground station to forward the flight to, repeatable: "
           "everything the vehicle sends is copied to it, and what it sends goes to the vehicle "
           "(udpout:127.0.0.1:14550 for QGroundControl)", scopes=frozenset({FLY}), repeatable=True,
           default_doc="none"),
    Option("lps_from", "--lps-from", _sender, None, "accept the LPS feed only from this sender, IP or IP:PORT",
           scopes=frozenset({FLY}), default_doc="the first sender heard, until it is silent for --target-timeout"),
    Option("target_message", "--target-message", _text, "auto", "what a MAVLink target is followed from",
           scopes=frozenset({FLY}), choices=("auto", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "FOLLOW_TARGET")),
    Option("speedup", "--speedup", in_range(0.01, 1000.0), 1.0, "bundled sim: run this many times faster; with "
           "--connect: the vehicle's own speed-up (SITL), for timeouts", scopes=frozenset({FLY})),
    Option("autopilot", "--autopilot", _text, "auto", "the vehicle's autopilot (auto: from its HEARTBEAT; another "
           "autopilot is an error)", scopes=frozenset({FLY}), choices=("auto", "ardupilot", "px4")),
    Option("output", "--output", _text, None, "velocity: SET_POSITION_TARGET_LOCAL_NED; attitude: "
           "SET_ATTITUDE_TARGET (offline: the law's four commands drive the model)",
           choices=("velocity", "attitude"), default_doc="velocity (flying), attitude (simulate, the paper)"),
    Option("airframe", "--airframe", _text, "auto", "what turns the law's V_C into attitude setpoints: ardrone "
           "(the paper's eqs. 17-20: a tilt is a speed) or multirotor (a velocity loop on the measured velocity)",
           choices=("auto", "ardrone", "multirotor"),
           default_doc="auto: ardrone for the bundled AR Drone (and the AR Drone model), multirotor for any "
                       "other vehicle (and the rigid-body model)"),
    Option("model", "--model", _text, "ardrone", "the offline vehicle: the paper's identified AR Drone 2.0 model, "
           "or a 1.5 kg rigid-body multirotor (the paper's eqs. 1-10)", scopes=frozenset({SIMULATE}),
           choices=("ardrone", "rigid-body")),
    Option("rate_hz", "--rate", in_range(10.0, 100.0, "Hz"), 20.0, "control rate", "Hz", scopes=frozenset({FLY})),
    Option("takeoff_alt_m", "--takeoff-alt", number(minimum=0.2), None, "take-off altitude", "m",
           scopes=frozenset({FLY}), default_doc="the target's start altitude (+ --alt-offset), at least 0.3"),
    Option("alt_offset_m", "--alt-offset", number(minimum=None), 0.0, "lift the mission target and the take-off "
           "(PX4's height estimate wanders: fly its missions 2.5 m up)", "m", scopes=frozenset({FLY})),
    Option("end_action", "--end", _text, "hold", "at the end: hold (LOITER) or land (until disarmed)",
           scopes=frozenset({FLY}), choices=("hold", "land")),
    Option("vehicle_sysid", "--sysid", _sysid, 1, "the vehicle's system id", scopes=frozenset({FLY})),
    Option("vehicle_compid", "--target-compid", _sysid, None, "the autopilot's component id",
           scopes=frozenset({FLY}), default_doc="the first component whose HEARTBEAT is an autopilot's"),
    Option("target_sysid", "--target-sysid", _sysid, None, "a MAVLink target's system id (as --target mavlink:N)",
           scopes=frozenset({FLY})),
    Option("duration_s", "--duration", number(), None, "tracking time, in vehicle seconds", "s",
           scopes=frozenset({FLY}), default_doc="the mission's duration_s"),
    Option("heartbeat_timeout_s", "--heartbeat-timeout", number(), 10.0, "wall seconds to wait for the vehicle's "
           "first HEARTBEAT", "s", scopes=frozenset({FLY})),
    Option("ready_timeout_s", "--ready-timeout", number(minimum=1.0), 120.0, "vehicle seconds for boot, EKF and "
           "pre-arm before giving up (exit 4)", "s", scopes=frozenset({FLY})),
    Option("target_timeout_s", "--target-timeout", number(), 1.0, "without a fresh target sample this long, hold",
           "s", scopes=frozenset({FLY})),
    Option("target_lost_end_s", "--target-lost-end", number(), 10.0, "a target lost this long ends the flight "
           "(exit 6)", "s", scopes=frozenset({FLY})),
    Option("metrics_from_s", "--metrics-from", number(), None, "the summary's metrics from this tracking time on",
           "s", scopes=frozenset({FLY}), default_doc="the mission's start_delay_s, or 0"),
    Option("log_dir", "--log-dir", Path, None, "where the .tlog, CSV, PNG and summary go", scopes=frozenset({FLY}),
           default_doc="runs/<name>-<time>"),
    Option("sim_param", "--sim-param", _sim_param, None, "a bundled-sim parameter NAME=VALUE (wind, noise, start-up "
           "timings), repeatable", scopes=frozenset({FLY}), repeatable=True),
    Option("fence_radius_m", "--fence-radius", number(minimum=0.1), 50.0, "the fence: a cylinder of this radius "
           "about home (the take-off point); the target is tracked at its edge when outside", "m"),
    Option("fence_alt_min_m", "--fence-alt-min", number(minimum=None), 0.2, "the fence's floor", "m"),
    Option("fence_alt_max_m", "--fence-alt-max", number(minimum=None), 30.0, "the fence's ceiling", "m"),
    Option("control_period_s", "--control-period", number(minimum=0.001), 0.05, "control period", "s",
           scopes=frozenset({SIMULATE})),
    Option("model_step_s", "--model-step", number(minimum=0.0001), 0.01, "model step", "s",
           scopes=frozenset({SIMULATE})),
    Option("out", "--out", Path, None, "output folder", scopes=frozenset({SIMULATE}),
           default_doc="runs/simulate-<mission>"),
    Option("figure_format", "--format", _text, "png", "the figure's file format", choices=("png", "svg", "pdf")),
    Option("wind_m_s", "--wind", number(), 0.0, "a steady wind", "m/s", scopes=frozenset({SIMULATE}), group=DIST),
    Option("wind_from_deg", "--wind-from", in_range(0.0, 360.0, "deg"), 0.0, "where the wind blows from, clockwise "
           "from north", "deg", scopes=frozenset({SIMULATE}), group=DIST),
    Option("gust_m_s", "--gust", number(), 0.0, "gusts: the std of a 2 s Gauss-Markov process (a third of it "
           "vertical)", "m/s", scopes=frozenset({SIMULATE}), group=DIST),
    Option("target_noise_m", "--target-noise", number(), 0.0, "the target is a measured feed: this std of noise "
           "per axis on its position, its velocity estimated (the preview law then looks nowhere ahead)", "m",
           scopes=frozenset({SIMULATE}), group=DIST),
    Option("telemetry_loss", "--telemetry-loss", in_range(0.0, 0.9), 0.0, "the fraction of control periods "
           "without telemetry (the last command held)", scopes=frozenset({SIMULATE}), group=DIST),
    Option("disturbance_seed", "--disturbance-seed", in_range(0, 2 ** 32 - 1), 0.0, "seed of the gusts, noise "
           "and loss", scopes=frozenset({SIMULATE}), group=DIST),
    Option("check", "--check", _flag, False, "connect, print what is ready and what is not (pre-arm, estimator, "
           "mode, failsafe parameters) and exit 0 if ready, else 4; never arms or changes a mode",
           scopes=frozenset({FLY})),
    Option("json", "--json", _flag, False, "print the summary as one JSON object at the end"),
    Option("quiet", "--quiet", _flag, False, "no live status line, no notes (warnings still show)",
           scopes=frozenset({FLY})),
    Option("k_v_1_s", "--k-v", number(), None, "gain of the velocity loop: the multirotor stage's, and the "
           "preview law's AR Drone stage's", "1/s", group=STAGE,
           default_doc="3 with the paper law (its feed-forward is the derivative of V_C), 4.5 with the preview law"),
    Option("tilt_max_deg", "--tilt-max", in_range(1.0, 45.0, "deg"), 20.0, "multirotor: the tilt limit", "deg",
           group=STAGE),
    Option("velocity_blend_s", "--velocity-blend", in_range(0.0, 10.0, "s"), 0.3, "the velocity loops close on "
           "the reported velocity plus its drift from the position estimate's rate, low-passed over this time "
           "(0: the reported velocity as it is; PX4's SIH velocity drifts 0.2 m/s off its position's rate)", "s",
           scopes=frozenset({FLY}), group=STAGE),
    # the law, eqs. 11-20
    Option("law", "--law", _text, "paper", "the tracking law: paper (eqs. 11-20) or preview (the paper's field "
           "closed on the measured velocity, the target's acceleration fed forward, a mission target looked "
           "ahead: README, 'The preview law')", choices=LAWS, group=LAW),
    Option("lookahead_s", "--lookahead", in_range(0.0, 10.0, "s"), 0.8, "preview law: half-width of the window "
           "a mission target is seen through horizontally (0: none; the vertical axis's is 1.5 s; a feed is never "
           "looked ahead)", "s", group=LAW),
    Option("v_max_m_s", "--v-max", number(), 3.78, "saturation of the gradient's length, eq. 13", "m/s", group=LAW),
    Option("dead_zone_m", "--dead-zone", number(allow_inf=True), 0.0, "dead-zone radius R ('inf' allowed)", "m",
           group=LAW),
    Option("k_yaw", "--k-yaw", number(), 1.0, "k_psi of eq. 20", group=LAW),
    Option("k_vh", "--k-vh", number(), 1.0, "k_Vh of eq. 19", group=LAW),
    Option("vcr_limit_m_s", "--vcr-limit", number(), 1.0, "upper limit of |V_Cr(x,y)|, eqs. 17-18", "m/s", group=LAW),
    Option("min_course_speed_m_s", "--min-course-speed", number(), 0.0, "below this horizontal |V_C| the yaw "
           "command is zero (0: the paper)", "m/s", group=LAW),
    Option("pitch_speed_m_s", "--pitch-speed", number(), 3.78, "speed of a full pitch command, eq. 18", "m/s",
           group=LAW),
    Option("roll_speed_m_s", "--roll-speed", number(), 2.88, "speed of a full roll command, eq. 17", "m/s",
           group=LAW),
)
BY_KEY = {o.key: o for o in OPTIONS}
LAW_FIELDS = ("v_max_m_s", "dead_zone_m", "k_yaw", "k_vh", "vcr_limit_m_s", "min_course_speed_m_s")
SCALE_FIELDS = ("pitch_speed_m_s", "roll_speed_m_s")


def options(scope: str) -> list[Option]:
    return [o for o in OPTIONS if scope in o.scopes]


def add_options(p: argparse.ArgumentParser, scope: str) -> None:
    """Every option of ``scope`` on a parser, with ``--params``; defaults stay None
    here, so that a params file can tell what the command line left unset."""
    groups: dict[str, Any] = {}
    for o in options(scope):
        g = p if o.group == "flight" else groups.setdefault(o.group, p.add_argument_group(o.group))
        shown = o.default_text()
        text = o.help + (f" [{o.unit}]" if o.unit else "") + (f" (default {shown})" if shown else "")
        if o.is_flag:
            g.add_argument(o.flag, dest=o.key, action="store_true", default=None, help=text)
        else:
            g.add_argument(o.flag, dest=o.key, type=o.parse, default=None, choices=o.choices, help=text,
                           action="append" if o.repeatable else "store")
    p.add_argument("--params", type=Path, help="YAML file setting any option by its key or flag name (flags win)")


def _params_doc(path: Path) -> dict:
    try:
        doc = parse_yaml(read_bounded(path, MAX_PARAMS_BYTES).decode("utf-8"))
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: cannot read parameter file: not UTF-8 text") from None
    except ValueError as exc:
        raise ConfigError(f"{path}: parameter file: {exc}") from None
    if doc is None:
        return {}
    if not isinstance(doc, dict):
        raise ConfigError(f"{path}: a parameter file must be a mapping of option: value")
    if isinstance(doc.get("config"), dict) and "exit_code" in doc:  # a flight's summary.json
        return {k: v for k, v in doc["config"].items() if k not in NOT_FROM_SUMMARY and v is not None}
    return doc


def _key_of(name) -> str | None:
    """An option's key from a params-file key: its key, or its flag's name."""
    if not isinstance(name, str):
        return None
    if name in BY_KEY:
        return name
    flag = "--" + name.replace("_", "-")
    return next((o.key for o in OPTIONS if o.flag == flag), None)


def _convert(o: Option, value, where: str):
    if o.is_flag:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: must be true or false, got {value!r}")
        return value
    if o.repeatable and isinstance(value, list):
        return [_convert(Option(**{**o.__dict__, "repeatable": False}), v, where) for v in value]
    if isinstance(value, (bool, dict, list)) or value is None:
        raise ConfigError(f"{where}: must be a single value, got {value!r}")
    if isinstance(value, (list, tuple)) and o.key == "target":  # a summary's tuple, written back
        value = ":".join(map(str, value))
    try:
        converted = o.parse(str(value))
    except (argparse.ArgumentTypeError, ValueError, OverflowError) as exc:
        raise ConfigError(f"{where}: {exc}") from None
    if o.choices is not None and converted not in o.choices:
        raise ConfigError(f"{where}: must be one of {', '.join(map(str, o.choices))}, got {value!r}")
    return [converted] if o.repeatable else converted


def resolve(args: argparse.Namespace, scope: str, notes: list[str] | None = None) -> dict[str, Any]:
    """The configuration of one command: the command line, then the ``--params``
    file for what it left unset, then the defaults (None where derived later)."""
    values = {o.key: getattr(args, o.key, None) for o in options(scope)}
    path = getattr(args, "params", None)
    if path:
        for name, value in _params_doc(path).items():
            key = _key_of(name)
            if key is None:
                raise ConfigError(f"{path}: {name}: unknown parameter (known: "
                                  f"{', '.join(o.key for o in options(scope))})")
            o = BY_KEY[key]
            if scope not in o.scopes:
                if notes is not None:
                    notes.append(f"{path}: {name}: not an option of {scope}: ignored")
                continue
            if values[key] is None:  # the command line wins
                values[key] = _convert(o, value, f"{path}: {name}")
    for o in options(scope):
        if values[o.key] is None:
            values[o.key] = o.default
    return values


def fence_of(values: dict[str, Any]) -> Fence:
    try:
        return Fence(radius_m=values["fence_radius_m"], alt_min_m=values["fence_alt_min_m"],
                     alt_max_m=values["fence_alt_max_m"])
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def k_v_of(values: dict[str, Any]) -> float:
    """The velocity loop's gain: as given, or the law's own default."""
    from apf_gcs.core.airframe import for_law

    if values.get("k_v_1_s") is not None:
        return float(values["k_v_1_s"])
    return for_law(values.get("law", "paper"), PreviewParams()).k_v_1_s


def multirotor_of(values: dict[str, Any]):
    from apf_gcs.core.airframe import MultirotorParams

    try:
        return MultirotorParams(k_v_1_s=k_v_of(values), tilt_max_deg=values["tilt_max_deg"])
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def preview_of(values: dict[str, Any]) -> PreviewParams:
    try:
        return PreviewParams(lookahead_s=values["lookahead_s"], k_v_1_s=k_v_of(values))
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def disturbances_of(values: dict[str, Any]):
    from .offline import Disturbances

    try:
        return Disturbances(wind_m_s=values["wind_m_s"], wind_from_deg=values["wind_from_deg"],
                            gust_m_s=values["gust_m_s"], target_noise_m=values["target_noise_m"],
                            telemetry_loss=values["telemetry_loss"], seed=int(values["disturbance_seed"]))
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def law_of(values: dict[str, Any]) -> tuple[LawParams, VehicleScales]:
    try:
        return (LawParams(**{k: values[k] for k in LAW_FIELDS}),
                VehicleScales(**{k: values[k] for k in SCALE_FIELDS}))
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def for_summary(values: dict[str, Any]) -> dict[str, Any]:
    """The configuration as JSON values, keyed as a params file takes them back."""
    out: dict[str, Any] = {}
    for key, v in values.items():
        if isinstance(v, Path):
            v = str(v.resolve())
        elif key == "target" and isinstance(v, tuple):
            v = ":".join(map(str, v))
        elif key == "lps_from" and isinstance(v, tuple):
            host = f"[{v[0]}]" if ":" in v[0] and v[1] is not None else v[0]
            v = host if v[1] is None else f"{host}:{v[1]}"
        elif isinstance(v, float) and not math.isfinite(v):
            v = str(v)  # 'inf' (a dead zone): JSON has no infinity, the parser takes the text
        out[key] = v
    return out


def markdown_table() -> str:
    """The README's option table, made from OPTIONS."""
    rows = ["| option | key (params file) | default | unit | meaning | in |", "|---|---|---|---|---|---|"]
    for o in OPTIONS:
        where = " and ".join(sorted(o.scopes)) if o.scopes != BOTH else "both"
        bar = "\\|"
        choice = f" ({bar.join(o.choices)})" if o.choices else ""
        default, meaning = o.default_text().replace("|", bar), o.help.replace("|", bar)
        rows.append(f"| `{o.flag}` | `{o.key}` | {default} | {o.unit} | {meaning}{choice} | {where} |")
    return "\n".join(rows)


def parser(prog: str, description: str, scope: str) -> OneLineParser:
    from apf_gcs import __version__

    p = OneLineParser(prog=prog, description=description)
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    add_options(p, scope)
    return p


if __name__ == "__main__":
    print(markdown_table())
