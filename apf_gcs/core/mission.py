"""Mission files: a YAML description of the target's motion, compiled into a
:class:`Trajectory` that gives the target's position and velocity (ENU m,
m/s) at any mission time.

The schema (every key optional unless marked; unknown keys are errors)::

    name: rectangle                 # text
    description: ...                # text
    start_m: [0.5, 0.5, 0.5]        # the target's first position, ENU m (required)
    drone_start_m: [0, 0, 0]        # where the drone starts (offline runs)
    start_delay_s: 20               # the target waits this long, then moves
    speed_m_s: 0.7                  # default speed of every moving segment, > 0
    repeat: 1                       # the path runs this many times, >= 1
    duration_s: 200                 # the run's length (default: path end + 10 s)
    altitude_steps:                 # at mission time at_s the altitude jumps by dz_m
      - {at_s: 60, dz_m: 0.5}
    path:                           # a list of segments, each a one-key mapping:
      - line: {to_m: [x, y] | [x, y, z], speed_m_s: s}
      - polyline: {points_m: [[x, y], ...], speed_m_s: s}   # >= 2 waypoints
      - arc: {center_m: [x, y], angle_deg: a, speed_m_s: s} # a > 0 counter-clockwise
      - circle: {center_m: [x, y], turns: 1, clockwise: false, speed_m_s: s}
      - figure_eight: {center_m: [x, y], radius_m: r, turns: 1, speed_m_s: s}
      - hold: {duration_s: d}
      - climb: {dz_m: dz, speed_m_s: s}                      # a vertical line
      - step: {dz_m: dz}                                     # an instant jump
      - recorded: {file: track.csv}  # CSV rows t,x,y,z (s, ENU m), t from 0
    obstacles: [...]                # keep-out volumes; avoidance, formation: mission_scene.py

A 2-D point keeps the current altitude. ``arc`` turns about ``center_m`` at
the current distance from it. ``figure_eight`` goes to ``center_m`` and flies
two tangent circles of ``radius_m`` east and west of it, crossing there.
``recorded`` plays a CSV relative to its own start; its positions are absolute.
A bad file raises :class:`MissionError` naming the file, the key and why.

Bounds, so that no file can make a run slow or large: a mission file is a regular file of at
most 1 MB, a recorded CSV one of at most 50 MB and 10^6 rows; every number is finite and at most
10^6 in size (10^5 m for a coordinate); a speed is in 0.001..100 m/s; ``repeat`` and ``turns``
are at most 1000; the compiled path has at most 20,000 pieces and lasts at most 10^6 s.
"""

from __future__ import annotations

import csv
import io
import math
from bisect import bisect_right
from dataclasses import dataclass
from pathlib import Path

from .argtypes import strict_float
from .errors import MissionError
from .files import parse_yaml, read_bounded
from .frames import Vec3
from .mission_scene import parse_avoidance, parse_formation, parse_obstacles
from .shapes import Obstacle

MAX_MISSION_BYTES = 1 << 20
MAX_RECORDED_BYTES = 50 << 20
MAX_RECORDED_ROWS = 1_000_000
MAX_NUMBER = 1e6
MAX_COORDINATE_M = 1e5
SPEED_RANGE_M_S = (1e-3, 100.0)
MAX_REPEAT = 1000
MAX_PIECES = 20_000
MAX_PATH_S = 1e6
MIN_RADIUS_M = 1e-3

TOP_KEYS = {"name", "description", "start_m", "drone_start_m", "start_delay_s", "speed_m_s",
            "repeat", "duration_s", "altitude_steps", "path", "obstacles", "avoidance", "formation"}
SEGMENT_KEYS = {
    "line": ({"to_m"}, {"speed_m_s"}),
    "polyline": ({"points_m"}, {"speed_m_s"}),
    "arc": ({"center_m", "angle_deg"}, {"speed_m_s"}),
    "circle": ({"center_m"}, {"turns", "clockwise", "speed_m_s"}),
    "figure_eight": ({"center_m", "radius_m"}, {"turns", "speed_m_s"}),
    "hold": ({"duration_s"}, set()),
    "climb": ({"dz_m"}, {"speed_m_s"}),
    "step": ({"dz_m"}, set()),
    "recorded": ({"file"}, set()),
}


# --- pieces of a trajectory: each gives position and velocity at local time tau

@dataclass(frozen=True, slots=True)
class Linear:
    """p(tau) = p0 + v tau, for a line, a climb or a hold (v = 0)."""

    duration_s: float
    p0: Vec3
    v: Vec3

    def at(self, tau: float) -> tuple[Vec3, Vec3]:
        p0, v = self.p0, self.v
        return (p0[0] + v[0] * tau, p0[1] + v[1] * tau, p0[2] + v[2] * tau), v

    @property
    def end(self) -> Vec3:
        return self.at(self.duration_s)[0]


@dataclass(frozen=True, slots=True)
class Arc:
    """A horizontal arc about (cx, cy) of radius r from angle theta0 at rate
    omega (rad/s, > 0 counter-clockwise), at altitude z."""

    duration_s: float
    cx: float
    cy: float
    r: float
    theta0: float
    omega: float
    z: float

    def at(self, tau: float) -> tuple[Vec3, Vec3]:
        th = self.theta0 + self.omega * tau
        c, s = math.cos(th), math.sin(th)
        speed = self.r * self.omega
        return (self.cx + self.r * c, self.cy + self.r * s, self.z), (-speed * s, speed * c, 0.0)

    @property
    def end(self) -> Vec3:
        return self.at(self.duration_s)[0]


@dataclass(frozen=True, slots=True)
class Recorded:
    """Linear interpolation of recorded samples; velocity is the slope."""

    duration_s: float
    t: tuple[float, ...]
    p: tuple[Vec3, ...]

    def at(self, tau: float) -> tuple[Vec3, Vec3]:
        i = min(max(bisect_right(self.t, tau) - 1, 0), len(self.t) - 2)
        t0, t1 = self.t[i], self.t[i + 1]
        p0, p1 = self.p[i], self.p[i + 1]
        a = (tau - t0) / (t1 - t0)
        dt = t1 - t0
        v = ((p1[0] - p0[0]) / dt, (p1[1] - p0[1]) / dt, (p1[2] - p0[2]) / dt)
        return (p0[0] + a * (p1[0] - p0[0]), p0[1] + a * (p1[1] - p0[1]), p0[2] + a * (p1[2] - p0[2])), v

    @property
    def end(self) -> Vec3:
        return self.p[-1]


Piece = Linear | Arc | Recorded
ZERO: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Trajectory:
    """The target's motion over mission time t (s, from the start of the run)."""

    name: str
    start_m: Vec3
    drone_start_m: Vec3
    start_delay_s: float
    duration_s: float
    pieces: tuple[Piece, ...]
    starts_s: tuple[float, ...]  # mission time at which each piece begins
    altitude_steps: tuple[tuple[float, float], ...] = ()  # (at_s, dz_m), sorted
    description: str = ""
    source: str = ""
    obstacles: tuple[Obstacle, ...] = ()  # keep-out volumes about the path (obstacles.py)
    formation: tuple | None = None  # (slots, FormationParams): several vehicles about the target (formation.py)
    avoidance: dict | None = None  # overrides of the obstacle field's gains (obstacles.AvoidParams)

    @property
    def path_end_s(self) -> float:
        if not self.pieces:
            return self.start_delay_s
        return self.starts_s[-1] + self.pieces[-1].duration_s

    def at(self, t_s: float) -> tuple[Vec3, Vec3]:
        """Position (ENU m) and velocity (ENU m/s) of the target at time t_s."""
        if t_s < self.start_delay_s or not self.pieces:
            pos, vel = self.start_m, ZERO
        elif t_s >= self.path_end_s:
            pos, vel = self.pieces[-1].end, ZERO
        else:
            i = bisect_right(self.starts_s, t_s) - 1
            pos, vel = self.pieces[i].at(t_s - self.starts_s[i])
        dz = 0.0
        for at_s, step_m in self.altitude_steps:
            if t_s >= at_s:
                dz += step_m
        if dz:
            pos = (pos[0], pos[1], pos[2] + dz)
        return pos, vel


# --- validation helpers: each names the key path it checks --------------------

class _Checker:
    def __init__(self, file: str) -> None:
        self.file = file

    def fail(self, key: str, reason: str) -> MissionError:
        return MissionError(self.file, key, reason)

    def mapping(self, value, key: str, required: set[str], optional: set[str]) -> dict:
        if not isinstance(value, dict):
            raise self.fail(key, f"must be a mapping, got {_kind(value)}")
        for k in value:
            if k not in required and k not in optional:
                known = ", ".join(sorted(required | optional))
                raise self.fail(f"{key}.{k}" if key else str(k), f"unknown key (known: {known})")
        for k in sorted(required):
            if k not in value:
                raise self.fail(f"{key}.{k}" if key else k, "missing")
        return value

    def number(self, value, key: str, *, positive: bool = False, non_negative: bool = False,
               limit: float = MAX_NUMBER) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(key, f"must be a number, got {_kind(value)}")
        try:
            value = float(value)
        except OverflowError:
            raise self.fail(key, f"must be at most {limit:g} in size, got a number of "
                                 f"{_digits(value)} digits") from None
        if not math.isfinite(value):
            raise self.fail(key, f"must be finite, got {value}")
        if abs(value) > limit:
            raise self.fail(key, f"must be at most {limit:g} in size, got {value:g}")
        if positive and value <= 0:
            raise self.fail(key, f"must be > 0, got {value:g}")
        if non_negative and value < 0:
            raise self.fail(key, f"must be >= 0, got {value:g}")
        return value

    def integer(self, value, key: str, minimum: int, maximum: int = MAX_REPEAT) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"must be a whole number, got {_kind(value)}")
        if not minimum <= value <= maximum:
            shown = value if abs(value) < 10**15 else f"a number of {_digits(value)} digits"
            raise self.fail(key, f"must be in {minimum}..{maximum}, got {shown}")
        return value

    def speed(self, value, key: str) -> float:
        lo, hi = SPEED_RANGE_M_S
        v = self.number(value, key, positive=True)
        if not lo <= v <= hi:
            raise self.fail(key, f"must be in {lo:g}..{hi:g} m/s, got {v:g}")
        return v

    def point(self, value, key: str, z_default: float | None) -> Vec3:
        if not isinstance(value, list) or len(value) not in ((2, 3) if z_default is not None else (3,)):
            want = "[x, y] or [x, y, z]" if z_default is not None else "[x, y, z]"
            raise self.fail(key, f"must be a list {want}, got {_kind(value)}")
        xs = [self.number(v, f"{key}[{i}]", limit=MAX_COORDINATE_M) for i, v in enumerate(value)]
        z = xs[2] if len(xs) == 3 else z_default
        assert z is not None  # a missing z was refused above unless there is a default
        return (xs[0], xs[1], z)

    def text(self, value, key: str) -> str:
        if not isinstance(value, str):
            raise self.fail(key, f"must be text, got {_kind(value)}")
        return value


def _digits(n: int) -> str:
    """The decimal digits of a whole number (str() refuses past 4,300 of them: then an estimate)."""
    try:
        return str(len(str(abs(n))))
    except ValueError:
        return f"about {int(abs(n).bit_length() * math.log10(2)) + 1}"


def _kind(value) -> str:
    if value is None:
        return "nothing"
    if isinstance(value, bool):
        return f"a boolean ({value})"
    if isinstance(value, (int, float)):
        return f"a number ({value!r})"
    if isinstance(value, str):
        return f"text ({value!r})" if len(value) < 40 else "text"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "a mapping"
    return type(value).__name__


def packaged_missions() -> dict[str, Path]:
    """The missions shipped in the package, by name."""
    from importlib.resources import files

    folder = Path(str(files("apf_gcs.missions")))
    return {p.stem: p for p in sorted(folder.glob("*.yaml"))}


def find_mission(spec: str | Path) -> Path:
    """A mission file: the path given, or else the packaged mission of that name."""
    path = Path(spec)
    if path.exists() or path.suffix or len(path.parts) > 1:
        return path
    packaged = packaged_missions()
    if str(spec) in packaged:
        return packaged[str(spec)]
    raise MissionError(str(spec), "", f"no such file, nor a packaged mission (packaged: {', '.join(packaged)})")


def load_mission(path: str | Path) -> Trajectory:
    """Read, validate and compile a mission file (or a packaged mission, by name)."""
    path = find_mission(path)
    try:
        text = read_bounded(path, MAX_MISSION_BYTES).decode("utf-8")
        doc = parse_yaml(text)
    except UnicodeDecodeError:
        raise MissionError(str(path), "", "cannot read: not UTF-8 text") from None
    except ValueError as exc:
        raise MissionError(str(path), "", str(exc)) from None
    return compile_mission(doc, str(path), base_dir=path.parent)


def compile_mission(doc, file: str = "<mission>", base_dir: Path = Path(".")) -> Trajectory:
    """Validate a parsed mission document and build its trajectory."""
    ck = _Checker(file)
    ck.mapping(doc, "", {"start_m"}, TOP_KEYS - {"start_m"})
    name = ck.text(doc.get("name", Path(file).stem), "name")
    description = ck.text(doc.get("description", ""), "description")
    start = ck.point(doc["start_m"], "start_m", None)
    drone_start = ck.point(doc.get("drone_start_m", [0.0, 0.0, 0.0]), "drone_start_m", None)
    delay = ck.number(doc.get("start_delay_s", 0.0), "start_delay_s", non_negative=True)
    speed = ck.speed(doc.get("speed_m_s", 0.7), "speed_m_s")
    repeat = ck.integer(doc.get("repeat", 1), "repeat", 1)
    segments = doc.get("path", [])
    if not isinstance(segments, list):
        raise ck.fail("path", f"must be a list of segments, got {_kind(segments)}")

    steps_doc = doc.get("altitude_steps", [])
    if not isinstance(steps_doc, list):
        raise ck.fail("altitude_steps", f"must be a list, got {_kind(steps_doc)}")
    steps = []
    for i, s in enumerate(steps_doc):
        key = f"altitude_steps[{i}]"
        ck.mapping(s, key, {"at_s", "dz_m"}, set())
        steps.append((ck.number(s["at_s"], f"{key}.at_s", non_negative=True), ck.number(s["dz_m"], f"{key}.dz_m")))

    builder = _Builder(ck, start, delay, speed, base_dir)
    for k in range(repeat):
        for i, seg in enumerate(segments):
            builder.segment(seg, f"path[{i}]")
        if k == 0 and len(builder.pieces) * repeat > MAX_PIECES:  # known after one pass: refuse at once
            raise ck.fail("repeat", f"{repeat} passes of {len(builder.pieces)} pieces: the path is too long (at "
                                    f"most {MAX_PIECES} pieces; lower repeat or turns)")

    path_end = builder.t
    duration = ck.number(doc.get("duration_s", path_end + 10.0), "duration_s", positive=True)
    return Trajectory(
        name=name,
        start_m=start,
        drone_start_m=drone_start,
        start_delay_s=delay,
        duration_s=duration,
        pieces=tuple(builder.pieces),
        starts_s=tuple(builder.starts),
        altitude_steps=tuple(sorted(steps)),
        description=description,
        source=file,
        obstacles=parse_obstacles(ck, doc.get("obstacles")),
        formation=parse_formation(ck, doc.get("formation")),
        avoidance=parse_avoidance(ck, doc.get("avoidance")),
    )


class _Builder:
    """Appends pieces, tracking where and when the target is."""

    def __init__(self, ck: _Checker, start: Vec3, t0: float, speed: float, base_dir: Path) -> None:
        self.ck, self.pos, self.t, self.speed, self.base_dir = ck, start, t0, speed, base_dir
        self.pieces: list[Piece] = []
        self.starts: list[float] = []
        self._csv_cache: dict[Path, Recorded] = {}

    def add(self, piece: Piece) -> None:
        if piece.duration_s <= 0.0:
            return
        if len(self.pieces) >= MAX_PIECES or self.t + piece.duration_s > MAX_PATH_S:
            raise self.ck.fail("path", f"the path is too long (at most {MAX_PIECES} pieces and {MAX_PATH_S:g} s; "
                                       "lower repeat or turns)")
        self.pieces.append(piece)
        self.starts.append(self.t)
        self.t += piece.duration_s
        self.pos = piece.end

    def line_to(self, target: Vec3, speed: float) -> None:
        d = tuple(target[k] - self.pos[k] for k in range(3))
        length = math.sqrt(sum(x * x for x in d))
        if length > 0:
            k = speed / length
            self.add(Linear(length / speed, self.pos, (d[0] * k, d[1] * k, d[2] * k)))

    def arc(self, cx: float, cy: float, angle_rad: float, speed: float, key: str) -> None:
        r = math.hypot(self.pos[0] - cx, self.pos[1] - cy)
        if r < MIN_RADIUS_M:
            raise self.ck.fail(f"{key}.center_m", f"the arc's centre is where the target already is "
                                                  f"(radius {r:g} m < {MIN_RADIUS_M:g} m)")
        theta0 = math.atan2(self.pos[1] - cy, self.pos[0] - cx)
        omega = math.copysign(speed / r, angle_rad)
        self.add(Arc(abs(angle_rad) / abs(omega), cx, cy, r, theta0, omega, self.pos[2]))

    def segment(self, seg, key: str) -> None:
        ck = self.ck
        if not isinstance(seg, dict) or len(seg) != 1:
            raise ck.fail(key, f"must be a one-key mapping such as {{line: ...}}, got {_kind(seg)}")
        kind, body = next(iter(seg.items()))
        if kind not in SEGMENT_KEYS:
            raise ck.fail(f"{key}.{kind}", f"unknown segment (known: {', '.join(SEGMENT_KEYS)})")
        key = f"{key}.{kind}"
        required, optional = SEGMENT_KEYS[kind]
        ck.mapping(body, key, required, optional)
        speed = ck.speed(body["speed_m_s"], f"{key}.speed_m_s") if "speed_m_s" in body else self.speed
        z = self.pos[2]
        if kind == "line":
            self.line_to(ck.point(body["to_m"], f"{key}.to_m", z), speed)
        elif kind == "polyline":
            pts = body["points_m"]
            if not isinstance(pts, list) or len(pts) < 2:
                got = f"{len(pts)}" if isinstance(pts, list) else _kind(pts)
                raise ck.fail(f"{key}.points_m", f"needs at least two waypoints, got {got}")
            for j, p in enumerate(pts):
                self.line_to(ck.point(p, f"{key}.points_m[{j}]", self.pos[2]), speed)
        elif kind == "arc":
            cx, cy, _ = ck.point(body["center_m"], f"{key}.center_m", z)
            angle = ck.number(body["angle_deg"], f"{key}.angle_deg")
            if angle == 0:
                raise ck.fail(f"{key}.angle_deg", "must not be 0")
            self.arc(cx, cy, math.radians(angle), speed, key)
        elif kind == "circle":
            cx, cy, _ = ck.point(body["center_m"], f"{key}.center_m", z)
            turns = ck.number(body.get("turns", 1), f"{key}.turns", positive=True, limit=MAX_REPEAT)
            cw = body.get("clockwise", False)
            if not isinstance(cw, bool):
                raise ck.fail(f"{key}.clockwise", f"must be true or false, got {_kind(cw)}")
            self.arc(cx, cy, (-1 if cw else 1) * 2 * math.pi * turns, speed, key)
        elif kind == "figure_eight":
            cx, cy, _ = ck.point(body["center_m"], f"{key}.center_m", z)
            r = ck.number(body["radius_m"], f"{key}.radius_m", positive=True, limit=MAX_COORDINATE_M)
            if r < MIN_RADIUS_M:
                raise ck.fail(f"{key}.radius_m", f"must be at least {MIN_RADIUS_M:g} m, got {r:g}")
            turns = ck.integer(body.get("turns", 1), f"{key}.turns", 1)
            self.line_to((cx, cy, z), speed)
            for _ in range(turns):
                self.arc(cx + r, cy, 2 * math.pi, speed, key)  # east lobe, counter-clockwise
                self.arc(cx - r, cy, -2 * math.pi, speed, key)  # west lobe, clockwise
        elif kind == "hold":
            self.add(Linear(ck.number(body["duration_s"], f"{key}.duration_s", positive=True), self.pos, ZERO))
        elif kind == "climb":
            dz = ck.number(body["dz_m"], f"{key}.dz_m")
            self.line_to((self.pos[0], self.pos[1], z + dz), speed)
        elif kind == "step":
            dz = ck.number(body["dz_m"], f"{key}.dz_m")
            self.pos = (self.pos[0], self.pos[1], z + dz)
        elif kind == "recorded":
            rec = self.recorded(ck.text(body["file"], f"{key}.file"), f"{key}.file")
            if rec.p[0] != self.pos:
                self.line_to(rec.p[0], speed)
            self.add(rec)

    def recorded(self, name: str, key: str) -> Recorded:
        path = (self.base_dir / name).resolve()
        if path in self._csv_cache:
            return self._csv_cache[path]
        try:
            text = read_bounded(path, MAX_RECORDED_BYTES).decode("utf-8")
            rows = list(csv.reader(io.StringIO(text, newline="")))
        except UnicodeDecodeError:
            raise self.ck.fail(key, f"cannot read {name}: not UTF-8 text") from None
        except (ValueError, csv.Error) as exc:
            raise self.ck.fail(key, f"cannot read {name}: {exc}") from None
        if len(rows) > MAX_RECORDED_ROWS + 1:
            raise self.ck.fail(key, f"{name}: more than {MAX_RECORDED_ROWS} rows")
        ts: list[float] = []
        ps: list[Vec3] = []
        for lineno, row in enumerate(rows, 1):
            if not row or (lineno == 1 and row[0].strip().lower() in ("t", "t_s", "time", "time_s")):
                continue
            try:
                if len(row) != 4:
                    raise ValueError(f"expected 4 columns t,x,y,z, got {len(row)}")
                t, x, y, z = (strict_float(c) for c in row)
                if max(abs(x), abs(y), abs(z)) > MAX_COORDINATE_M or abs(t) > MAX_PATH_S:
                    raise ValueError("a value out of range")
                if ts and t <= ts[-1]:
                    raise ValueError(f"time {t:g} does not increase")
            except ValueError as exc:
                raise self.ck.fail(key, f"{name} line {lineno}: {exc}") from None
            ts.append(t)
            ps.append((x, y, z))
        if len(ts) < 2:
            raise self.ck.fail(key, f"{name}: needs at least two samples, got {len(ts)}")
        t0 = ts[0]
        rec = Recorded(ts[-1] - t0, tuple(t - t0 for t in ts), tuple(ps))
        self._csv_cache[path] = rec
        return rec
