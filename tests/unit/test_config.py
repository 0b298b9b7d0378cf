"""Options as types (apf_gcs/core/options.py, declared in apf_gcs/tools/config.py): the
command line, --params files, summary.json and the reference tables come from the
dataclasses' fields."""

import json
import math
from pathlib import Path

import pytest

from apf_gcs.core import options
from apf_gcs.core.errors import ConfigError
from apf_gcs.flight.specs import LpsSpec
from apf_gcs.tools.config import FlyOptions, SimulateOptions, elsewhere

ROOT = Path(__file__).resolve().parents[2]


def resolve(cls, *argv, notes=None):
    p = options.parser(cls, "apf-gcs", "")
    argv = (["mission.yaml"] if cls is SimulateOptions else []) + list(argv)
    return options.resolve(cls, p.parse_args(argv), "simulate" if cls is SimulateOptions else "apf-gcs", notes,
                           elsewhere(cls))


def test_that_a_params_file_takes_keys_or_flag_names_and_the_command_line_wins(tmp_path):
    (tmp_path / "p.yaml").write_text("k_yaw: 0.5\ndead-zone: .inf\nv-max: 2.0\nend: land\nrate: 50\noutput: velocity\n")
    v = resolve(FlyOptions, "--params", str(tmp_path / "p.yaml"), "--v-max", "1.4")
    law = v.law.params()
    assert (law.k_yaw, law.dead_zone_m, law.v_max_m_s) == (0.5, math.inf, 1.4)
    assert (v.end_action, v.rate_hz, v.output, v.speedup) == ("land", 50.0, "velocity", 1.0)


def test_that_simulate_ignores_flight_keys_with_a_note(tmp_path):
    (tmp_path / "p.yaml").write_text("rate_hz: 50\nend: land\nspeedup: 10\nk_vh: 0.5\n")
    notes = []
    v = resolve(SimulateOptions, "--params", str(tmp_path / "p.yaml"), notes=notes)
    assert v.law.k_vh == 0.5 and "rate_hz" not in options.flat(v)
    assert v.end_action == "land"  # a flight's end, which simulate takes: the mission to its end
    assert notes == [f"{tmp_path / 'p.yaml'}: rate_hz: not an option of simulate: ignored",
                     f"{tmp_path / 'p.yaml'}: speedup: not an option of simulate: ignored"]


@pytest.mark.parametrize(("text", "message"), [
    ("k_yaw: lots\n", "k_yaw: not a number"), ("kyaw: 1\n", "kyaw: unknown parameter"),
    ("output: sideways\n", "output: must be one of"), ("k_vh: .nan\n", "k_vh: must be finite"),
    ("[1, 2]\n", "must be a mapping"), ("k_yaw: [1]\n", "k_yaw: must be a single value"),
    ("speedup: 0\n", "speedup: must be in 0.01..1000"), ("rate: 5\n", "rate: must be in 10..100 Hz"),
    ("json: yes please\n", "json: must be true or false"), ("sysid: 1e400\n", "sysid: not a whole number"),
    ("v_max_m_s: " + "9" * 400 + "\n", "v_max_m_s: must be finite"),
    ("v_max_m_s: " + "9" * 5000 + "\n", "parameter file: invalid YAML: .*4300 digits"),
    ("a: " + "[" * 5000 + "\n", "parameter file: line 1: invalid YAML: exceeded maximum nesting depth"),
])
def test_that_a_bad_params_file_is_one_clear_error(tmp_path, text, message):
    (tmp_path / "bad.yaml").write_text(text)
    with pytest.raises(ConfigError, match=message.replace("[", "\\[")) as exc:
        resolve(FlyOptions, "--params", str(tmp_path / "bad.yaml"))
    assert "\n" not in str(exc.value)


def test_that_a_missing_or_odd_params_file_is_one_clear_error(tmp_path):
    with pytest.raises(ConfigError, match="parameter file: no such file"):
        resolve(FlyOptions, "--params", str(tmp_path / "none.yaml"))
    for odd in (tmp_path, "/dev/zero"):
        with pytest.raises(ConfigError, match="not a regular file"):
            resolve(FlyOptions, "--params", str(odd))


def test_that_the_summarys_config_reads_back_as_a_params_file(tmp_path):
    v = resolve(FlyOptions, "--mission", "missions/circle.yaml", "--v-max", "1.4", "--dead-zone", "inf",
                "--target", "lps:127.0.0.1:15000", "--sim-param", "SIM_WIND_SPD=1", "--lps-from", "10.0.0.5:7")
    assert v.target == LpsSpec("127.0.0.1", 15000)
    summary = {"mission": "circle", "exit_code": 0, "config": options.for_summary(v)}
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    again = options.flat(resolve(FlyOptions, "--params", str(tmp_path / "summary.json")))
    for key, value in options.flat(v).items():
        if key not in options.NOT_FROM_SUMMARY:
            assert again[key] == (value.resolve() if isinstance(value, Path) else value), key


@pytest.mark.parametrize(("given", "pymavlink_form"), [
    ("udpin:127.0.0.1:14540", "udpin:127.0.0.1:14540"), ("tcp:localhost:5760", "tcp:localhost:5760"),
    ("udp://:14540", "udpin:0.0.0.0:14540"), ("udpin://127.0.0.1:14550", "udpin:127.0.0.1:14550"),
    ("udpout://10.0.0.2:14550", "udpout:10.0.0.2:14550"), ("tcp://127.0.0.1:5760", "tcp:127.0.0.1:5760"),
    ("serial:///dev/ttyACM0:57600", "/dev/ttyACM0,57600"), ("/dev/ttyUSB0,115200", "/dev/ttyUSB0,115200"),
])
def test_that_connection_strings_are_read_in_pymavlinks_and_mavsdks_forms(given, pymavlink_form):
    assert resolve(FlyOptions, "--connect", given).connect == pymavlink_form


@pytest.mark.parametrize(("given", "why"), [("foo:bar", "unknown form"), ("udp:14550", "expected KIND:HOST:PORT"),
                                             ("tcp:host:99999", "not in 0..65535"), ("ftp://x:1", "unknown scheme"),
                                             ("serial://ttyS0", "absolute path"), ("/dev/ttyS0,fast", "baud rate")])
def test_that_a_bad_connection_string_is_one_line_naming_it_and_the_accepted_forms(given, why, capsys):
    with pytest.raises(SystemExit) as exc:
        resolve(FlyOptions, "--connect", given)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and why in err and repr(given) in err and "accepted: udpin:HOST:PORT" in err
    assert err.count("\n") == 1


@pytest.mark.parametrize(("argv", "names"), [
    (("--pad-radius", "-1"), "--pad-radius"), (("--land-attempts", "0"), "--land-attempts"),
    (("--land-approach-alt", "nan"), "--land-approach-alt"), (("--descent-speed", "inf"), "--descent-speed"),
    (("--end", "land-on-pad"), "--end"), (("--land-attempts", "2.5"), "--land-attempts")])
def test_that_a_bad_landing_option_is_one_line_naming_it(argv, names, capsys):
    with pytest.raises(SystemExit) as exc:
        resolve(FlyOptions, *argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and names in err and err.count("\n") == 1, err



@pytest.mark.parametrize(("argv", "names"), [
    (("--vehicle-pose", "gps:1"), "--vehicle-pose"), (("--vehicle-pose", "lps:host"), "--vehicle-pose"),
    (("--vehicle-pose", "mocap:kinect:10.0.0.1:drone"), "--vehicle-pose"),
    (("--vehicle-pose", "mocap:vicon:10.0.0.1:"), "--vehicle-pose"), (("--pose-frame", "xyz"), "--pose-frame"),
    (("--pose-origin", "1,2"), "--pose-origin"), (("--pose-origin=91,0,0",), "--pose-origin"),
    (("--pose-origin", "nan,0,0"), "--pose-origin"), (("--pose-timeout", "0"), "--pose-timeout"),
    (("--pose-timeout", "inf"), "--pose-timeout"), (("--target", "mocap:optitrack:host"), "--target")])
def test_that_a_bad_pose_option_is_one_line_naming_it(argv, names, capsys):
    with pytest.raises(SystemExit) as exc:
        resolve(FlyOptions, *argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and names in err and err.count("\n") == 1, err


def test_that_the_pose_options_read_back_as_given():
    o = resolve(FlyOptions, "--vehicle-pose", "mocap:optitrack:192.168.1.10:drone", "--pose-frame", "yup",
                "--pose-origin=-35.5,149.25,580", "--pose-timeout", "1.5", "--target", "lps:0.0.0.0:5006")
    assert str(o.pose.pose_source) == "mocap:optitrack:192.168.1.10:drone" and o.pose.pose_frame == "yup"
    assert o.pose.pose_origin == (-35.5, 149.25, 580.0) and o.pose.pose_timeout_s == 1.5


@pytest.mark.parametrize(("argv", "names"), [
    (("--max-speed", "nan"), "--max-speed"), (("--max-speed", "0"), "--max-speed"),
    (("--max-vertical-speed", "-1"), "--max-vertical-speed"), (("--max-accel", "inf"), "--max-accel"),
    (("--max-late", "1.5"), "--max-late"), (("--max-gap", "0"), "--max-gap"),
    (("--max-slow", "nan"), "--max-slow"), (("--max-slow", "-0.1"), "--max-slow"),
    (("--failsafe-timeout", "nan"), "--failsafe-timeout"), (("--speedup", "maximum"), "--speedup"),
    (("--speedup", "inf"), "--speedup"), (("--pose-agree-m", "0"), "--pose-agree-m"),
    (("--pose-agree-s", "inf"), "--pose-agree-s"), (("--pose-recover-s", "-2"), "--pose-recover-s")])
def test_that_a_bad_limit_schedule_or_agreement_option_is_one_line_naming_it(argv, names, capsys):
    with pytest.raises(SystemExit) as exc:
        resolve(FlyOptions, *argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and names in err and err.count("\n") == 1, err


def test_that_the_limit_options_read_back_as_given_and_max_is_a_speed_up():
    import math

    o = resolve(FlyOptions, "--max-speed", "2.5", "--max-accel", "1", "--max-late", "0.1", "--set-failsafe-params",
                "--speedup", "max")
    assert (o.limits.max_speed_m_s, o.limits.max_accel_m_s2, o.limits.max_late) == (2.5, 1.0, 0.1)
    assert o.limits.set_failsafe_params and math.isinf(o.speedup)


def test_that_every_flag_a_flight_config_shares_by_name_reaches_it_as_given():
    """tools/live.py copies the options that FlightConfig has a field of the same name for; the others are
    made (MADE_FIELDS). Every one of these flags, given a value that is not its default, reads back there."""
    from apf_gcs.tools.live import MADE_FIELDS, build_parser, copied_options, flight_config

    given = {"--rate": ("rate_hz", 25.0), "--sysid": ("vehicle_sysid", 3), "--target-compid": ("vehicle_compid", 7),
             "--autopilot": ("autopilot", "px4"), "--duration": ("duration_s", 33.0), "--speedup": ("speedup", 4.0),
             "--heartbeat-timeout": ("heartbeat_timeout_s", 7.0), "--ready-timeout": ("ready_timeout_s", 50.0),
             "--target-timeout": ("target_timeout_s", 2.0), "--target-lost-end": ("target_lost_end_s", 4.0),
             "--velocity-blend": ("velocity_blend_s", 0.2), "--fence-margin": ("fence_margin_m", 2.0),
             "--fence-action": ("fence_action", "land"), "--pose-timeout": ("pose_timeout_s", 0.7),
             "--pose-agree-m": ("pose_agree_m", 0.6), "--pose-agree-s": ("pose_agree_s", 0.8),
             "--pose-recover-s": ("pose_recover_s", 3.0), "--max-speed": ("max_speed_m_s", 3.0),
             "--max-vertical-speed": ("max_vertical_m_s", 1.0), "--max-accel": ("max_accel_m_s2", 2.0),
             "--max-late": ("max_late", 0.3), "--max-gap": ("max_gap_s", 1.0), "--max-slow": ("max_slow", 0.25),
             "--failsafe-timeout": ("failsafe_timeout_s", 0.4)}
    argv = ["--connect", "udpin:127.0.0.1:14540", "--mission", "circle"]
    for flag, (_, value) in given.items():
        argv += [flag, str(value)]
    opts = options.resolve(FlyOptions, build_parser().parse_args(argv), "apf-gcs")
    cfg = flight_config(opts, 1.5)
    assert {name: getattr(cfg, name) for name, _ in given.values()} == dict(given.values())
    assert {name for name, _ in given.values()} <= set(copied_options(opts))  # copied, not made
    assert not MADE_FIELDS & set(copied_options(opts))
    assert (cfg.law_name, cfg.output, cfg.takeoff_alt_m) == ("preview", "attitude", 1.5)  # made: a real vehicle's
