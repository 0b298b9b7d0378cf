"""Property tests of the parsers that take bytes from outside: the LPS line, the
mission file and the params file. Whatever the bytes, each either gives a value
that is finite and in bounds or is refused in one line (or counted); and what
a well-formed input says, it reads back."""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from apf_gcs.core import options
from apf_gcs.core.errors import ConfigError, MissionError
from apf_gcs.core.mission import compile_mission, load_mission
from apf_gcs.flight.targets import MAX_ABS_POSITION_M, LpsTarget, parse_lps_line
from apf_gcs.tools.config import FlyOptions, elsewhere

SETTINGS = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
coordinate = st.floats(-1e4, 1e4, allow_nan=False)
times = st.floats(0.0, 1e6, allow_nan=False)
speed = st.floats(-500.0, 500.0, allow_nan=False)  # a feed's velocity is bounded at 1e3 m/s


@SETTINGS
@given(st.binary(max_size=600))
def test_that_any_datagram_is_counted_once_and_never_raises(data):
    feed = LpsTarget("127.0.0.1", 0, timeout_s=1.0)
    feed.feed(data, ("127.0.0.1", 5000), now_mono_s=10.0)
    assert feed.stats["datagrams"] == 1
    if feed.est.p is not None:  # whatever was accepted is a finite point within the local frame
        assert all(math.isfinite(x) and abs(x) <= MAX_ABS_POSITION_M for x in feed.est.p)


@SETTINGS
@given(st.text(max_size=200))
def test_that_any_line_is_a_sample_in_bounds_or_none(line):
    parsed = parse_lps_line(line)
    if parsed is not None:
        t, p, v = parsed
        assert all(math.isfinite(x) for x in (t, *p, *(v or ())))


@SETTINGS
@given(times, coordinate, coordinate, coordinate, st.booleans(), st.none() | st.tuples(speed, speed, speed))
def test_that_a_well_formed_sample_reads_back_as_written(t, x, y, z, as_json, v):
    if as_json:
        d = {"t": t, "x": x, "y": y, "z": z} | ({"vx": v[0], "vy": v[1], "vz": v[2]} if v else {})
        line = json.dumps(d)
    else:
        line = ",".join(repr(c) for c in (t, x, y, z, *(v or ())))
    parsed = parse_lps_line(line)
    assert parsed is not None
    assert parsed[0] == pytest.approx(t) and parsed[1] == pytest.approx((x, y, z))
    assert (parsed[2] is None) == (v is None) and (v is None or parsed[2] == pytest.approx(v))


@SETTINGS
@given(st.binary(max_size=800))
def test_that_any_mission_file_compiles_or_is_one_line_naming_it(data):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "m.yaml"
        path.write_bytes(data)
        try:
            traj = load_mission(path)
        except MissionError as exc:
            assert "\n" not in str(exc) and str(path) in str(exc)
            return
    for t in (0.0, traj.duration_s / 2, traj.duration_s):
        pos, vel = traj.at(t)
        assert all(math.isfinite(c) for c in (*pos, *vel))


@SETTINGS
@given(st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50)), min_size=2, max_size=6),
       st.floats(0.1, 5.0), st.floats(0.0, 10.0))
def test_that_a_polyline_mission_is_continuous_and_at_its_speed(points, speed, delay):
    traj = compile_mission({"start_m": [points[0][0], points[0][1], 1.0], "speed_m_s": speed, "start_delay_s": delay,
                            "path": [{"polyline": {"points_m": [list(p) for p in points]}}]})
    n = 400
    dt = traj.path_end_s / n
    prev = traj.at(0.0)[0]
    for k in range(1, n + 1):
        pos, vel = traj.at(k * dt)
        assert math.dist(pos, prev) <= speed * dt + 1e-6  # no jumps: it moves at most at its speed
        assert math.hypot(*vel) == pytest.approx(speed, abs=1e-6) or math.hypot(*vel) == 0.0
        prev = pos
    assert traj.at(traj.path_end_s + 1)[0] == pytest.approx((*points[-1], 1.0))


PARSER = options.parser(FlyOptions, "apf-gcs", "")
OTHERS = elsewhere(FlyOptions)
KEYS = sorted(options.leaf_map(FlyOptions)) + ["kyaw", "params", ""]
VALUES = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(), st.text(max_size=12),
                   st.booleans(), st.none(), st.lists(st.integers(), max_size=2))


@SETTINGS
@given(st.dictionaries(st.sampled_from(KEYS), VALUES, max_size=4) | st.binary(max_size=300).map(lambda b: b))
def test_that_any_params_file_resolves_to_finite_options_or_one_line(doc):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "p.yaml"
        if isinstance(doc, bytes):
            path.write_bytes(doc)
        else:
            import yaml

            path.write_text(yaml.safe_dump(doc))
        try:
            opts = options.resolve(FlyOptions, PARSER.parse_args(["--params", str(path)]), "apf-gcs", [], OTHERS)
        except ConfigError as exc:
            assert "\n" not in str(exc)
            return
    for key, value in options.flat(opts).items():
        if isinstance(value, float):
            assert not math.isnan(value) and (math.isfinite(value) or key == "dead_zone_m"), (key, value)
