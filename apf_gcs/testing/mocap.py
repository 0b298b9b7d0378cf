"""A motion-capture stand-in for the SITL tests: the simulator's own truth of the
vehicle (ArduPilot's SIM_STATE, PX4 SIH's HIL_STATE_QUATERNION), as a positioning
system would measure it, streamed to apf-gcs's ``--vehicle-pose lps:`` in the LPS
line format.

It reads the truth through an :class:`~apf_gcs.testing.sitl.Observer` (a second
MAVLink client), takes the first sample as the origin (the vehicle boots where
its home is), and sends ENU metres and the yaw, ``rate_hz`` samples per vehicle
second, with Gaussian noise of ``noise_m`` per axis, ``latency_s`` late, and a
fraction ``drop`` of samples lost. ``stop()`` silences it (a pose feed that dies
in flight); ``truth_enu()`` is the truth in the same frame, for measuring.
"""

from __future__ import annotations

import collections
import contextlib
import json
import math
import random
import re
import shutil
import socket
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from apf_gcs.core import frames
from apf_gcs.core.frames import Vec3

from .procs import MISSION_DIR, SITL_ALT_OFFSET_M, finish, free_udp_port, gcs
from .relay import Losses, Relay
from .sitl import TRUTH_MESSAGE, Observer, slipped, start

# where each simulator puts its vehicle: the estimator's origin, whose magnetic declination its compass needs
ORIGIN = {"ardupilot": "-35.363261,149.16523,584", "px4": "47.3977432,8.5455942,489.4"}
# the parameter files docs/indoors.md gives, read by the tests so the tested files are the documented ones
PARAM_FILES = {"ardupilot": "ardupilot-indoors.parm", "px4": "px4-indoors.params"}
LAND_MODE = {"ardupilot": 9, "px4": 100925440}  # HEARTBEAT custom_mode: LAND, AUTO.LAND
SIM_GPS_OFF = {"ardupilot": {"SIM_GPS1_ENABLE": 0.0}, "px4": {"SENS_EN_GPSSIM": 0.0}}  # the simulator's GPS, off


def indoor_params(kind: str) -> dict[str, float]:
    """The documented parameter file of this autopilot, plus its simulator's GPS switched off."""
    from .sitl import ROOT

    params: dict[str, float] = {}
    for line in (ROOT / "docs" / "params" / PARAM_FILES[kind]).read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            name, value = line.replace(",", " ").split()[:2]
            params[name] = float(value)
    return params | SIM_GPS_OFF[kind]


def truth_of(kind: str, m) -> tuple[float, float, float, float]:
    """(lat deg, lon deg, alt m, yaw NED rad) of a truth message."""
    if kind == "px4":
        _, _, yaw = frames.quaternion_to_euler(tuple(m.attitude_quaternion))
        return m.lat / 1e7, m.lon / 1e7, m.alt / 1000.0, yaw
    if getattr(m, "lat_int", 0):
        return m.lat_int / 1e7, m.lon_int / 1e7, m.alt, m.yaw
    return m.lat, m.lon, m.alt, m.yaw


class MocapStandin:
    def __init__(self, obs: Observer, kind: str, port: int, speedup: float, rate_hz: float = 30.0,
                 noise_m: float = 0.005, latency_s: float = 0.02, drop: float = 0.0, seed: int = 0) -> None:
        self.obs, self.kind, self.port, self.speedup = obs, kind, port, speedup
        self.rate_hz, self.noise_m, self.latency_s, self.drop = rate_hz, noise_m, latency_s, drop
        self.rng = random.Random(seed)
        self.origin: tuple[float, float, float] | None = None
        self.sent = self.dropped = 0
        self.history: collections.deque[tuple[float, Vec3]] = collections.deque(maxlen=20000)  # (t, truth ENU)
        self._stop = threading.Event()
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        obs.request(TRUTH_MESSAGE[kind], 50)
        obs.wait(lambda o: TRUTH_MESSAGE[kind] in o.last, 30, f"the simulator's truth ({TRUTH_MESSAGE[kind]})")
        self._thread = threading.Thread(target=self._run, daemon=True, name="mocap-standin")
        self._thread.start()

    def truth_enu(self) -> Vec3:
        """The newest truth, ENU metres about the origin."""
        return self._enu(self.obs.last[TRUTH_MESSAGE[self.kind]])[0]

    def _enu(self, m) -> tuple[Vec3, float]:
        lat, lon, alt, yaw_ned = truth_of(self.kind, m)
        if self.origin is None:
            self.origin = (lat, lon, alt)
        ned = frames.geodetic_to_ned(lat, lon, alt, *self.origin)
        return frames.ned_to_enu(ned), frames.yaw_ned_to_enu(yaw_ned)

    def _run(self) -> None:
        pending: collections.deque[tuple[float, bytes]] = collections.deque()  # (send at, line)
        last, next_t = None, -math.inf
        while not self._stop.is_set():
            m = self.obs.last.get(TRUTH_MESSAGE[self.kind])
            now = time.monotonic()
            t = now * self.speedup  # the system's clock: the vehicle's rate (a simulated one runs at the speed-up)
            if m is not None and m is not last and t >= next_t:
                last, next_t = m, max(next_t + 1.0 / self.rate_hz, t - 1.0 / self.rate_hz)
                p, yaw = self._enu(m)
                self.history.append((t, p))
                if self.rng.random() < self.drop:
                    self.dropped += 1
                else:
                    noisy = [round(c + self.rng.gauss(0.0, self.noise_m), 4) for c in p]
                    line = json.dumps({"t": round(t, 4), "x": noisy[0], "y": noisy[1], "z": noisy[2],
                                       "yaw": round(yaw, 4)})
                    pending.append((now + self.latency_s / self.speedup, line.encode()))
            while pending and pending[0][0] <= now:
                self._sock.sendto(pending.popleft()[1], ("127.0.0.1", self.port))
                self.sent += 1
            time.sleep(0.002)

    def stop(self) -> None:
        """The positioning system goes silent."""
        self._stop.set()
        self._thread.join(2)

    def close(self) -> None:
        self.stop()
        self._sock.close()


@dataclass
class Flown:
    """What a GPS-free flight left: apf-gcs's exit, summary and stderr; the estimate's distance from the
    truth in flight; and, after a pose feed that stopped, the vehicle's fate in the simulator's truth."""

    rc: int = -1
    summary: dict | None = None
    err: str = ""
    apart_m: list | None = None
    apart_at_ms: list = field(default_factory=list)  # the vehicle time of each of apart_m
    disarmed_after_s: float | None = None  # wall seconds from the feed's stop to the vehicle's disarm
    truth_up_m: float | None = None  # the truth's height when it was disarmed
    modes: list | None = None
    truth_from_home_m: float = 0.0  # the truth's farthest from where it took off, horizontally, in flight
    # when the vehicle was first in its landing mode (the flight's end, or the autopilot's): the estimate's
    # farthest from the truth until then, and the truth's from home
    at_land: tuple[float, float] | None = None


SEA_LEVEL_RESET_M = 400.0  # a disagreement this large is PX4's height reset to the barometer's (home 489.4 m)


def sea_level_reset(kind: str, summary: dict | None) -> bool:
    """Did PX4 SIH reset its height to the barometer's height above the sea in the take-off (about 489 m below
    the pose)? PX4's own estimator does so now and then on a GPS-free cold boot, before the test's own
    perturbation; apf-gcs names it (exit 16, a disagreement in the take-off) and lands, as it should."""
    reason = str((summary or {}).get("end_reason", ""))
    found = re.search(r"([0-9.]+) m apart for over .* in the take-off", reason)
    return kind == "px4" and found is not None and float(found.group(1)) > SEA_LEVEL_RESET_M


def px4_take_off_trouble(kind: str, summary: dict | None) -> str | None:
    """What PX4 SIH's own estimator did to a GPS-free take-off, before any test's perturbation, that apf-gcs
    rightly landed on (exit 16), or None: its height reset to the sea level's (``sea_level_reset``), or a climb
    whose estimate strays too far from the pose for the pose's delay to be ranked ("pose feed unclear": a good
    feed, judged on PX4's estimate, 0.1-0.2 m from the pose on the climb)."""
    if sea_level_reset(kind, summary):
        return "PX4 SIH reset its height to the sea level's in the take-off"
    if kind == "px4" and str((summary or {}).get("end_reason", "")).startswith("pose feed unclear"):
        return "PX4 SIH's climb did not rank the pose's delay (its estimate strayed from the pose)"
    return None


def once_more_if_unsound(kind: str, tmp_path: Path, speedup: int, fly, untouched=lambda: True):
    """``fly(speedup)``; once more on a fresh SITL, saying so, while the test had changed nothing yet
    (``untouched()``), if PX4's estimator troubled the take-off (``px4_take_off_trouble``), or apf-gcs said its own
    schedule slipped (exit 14: a loaded machine's, no measurement; then at half the speed-up, as ``sitl.flown``)."""
    out = fly(speedup)
    if not untouched():
        return out
    if (trouble := px4_take_off_trouble(kind, out.summary)) is not None:
        print(f"{trouble} ({out.summary['end_reason']!r}): its estimator's, not the test's; flying again on a "
              "fresh one")
    elif slipped(out):
        speedup = max(1, speedup // 2)
        print(f"{kind} at speed-up {speedup * 2}: the machine was too busy ({(out.summary or {}).get('error')}): "
              f"flying again on a fresh one at {speedup}")
    else:
        return out
    for child in tmp_path.iterdir():
        shutil.rmtree(child) if child.is_dir() else child.unlink()
    return fly(speedup)


def fly_indoors(kind: str, tmp_path: Path, udp_port: int, speedup: int, instance: int, *flags: str,
                mission: str = "circle", stop_after_rows: int | None = None, gps: bool = False,
                params: dict[str, float] | None = None, losses: Losses | None = None,
                losses_after_rows: int = 0, params_with_losses: dict[str, float] | None = None, **standin) -> Flown:
    """One GPS-free flight (``_fly_indoors``), flown again after PX4's height reset in its take-off, or at half the
    speed-up after a slipped schedule (``once_more_if_unsound``)."""
    def fly(at: int) -> Flown:
        return _fly_indoors(kind, tmp_path, udp_port, at, instance, *flags, mission=mission,
                            stop_after_rows=stop_after_rows, gps=gps, params=params, losses=losses,
                            losses_after_rows=losses_after_rows, params_with_losses=params_with_losses, **standin)
    return once_more_if_unsound(kind, tmp_path, speedup, fly, lambda: losses is None or not losses.on)


def _fly_indoors(kind: str, tmp_path: Path, udp_port: int, speedup: int, instance: int, *flags: str,
                 mission: str = "circle", stop_after_rows: int | None = None, gps: bool = False,
                 params: dict[str, float] | None = None, losses: Losses | None = None,
                 losses_after_rows: int = 0, params_with_losses: dict[str, float] | None = None, **standin) -> Flown:
    """One GPS-free flight from a cold boot, the pose from a MocapStandin (``standin``: its rate, noise,
    latency, loss); ``stop_after_rows``: the pose feed dies once the track has logged this many rows, and the
    vehicle is watched until it is disarmed. ``gps``: the same flight with the simulator's GPS and the stock
    parameters, no pose feed (the stand-in still measures the truth). ``params``: set over the documented file.
    ``losses``: apf-gcs's link runs through a :func:`~apf_gcs.testing.relay.Relay` (TCP or UDP), whose
    losses are switched on once the track has logged ``losses_after_rows`` rows, and ``params_with_losses`` set
    then (for example the simulator's IMU biases, so that an estimate coasting on its IMU drifts)."""
    out = Flown()
    boot = None if gps else indoor_params(kind) | (params or {})
    with contextlib.ExitStack() as stack:
        sitl = stack.enter_context(start(kind, speedup, instance, observer=True, params=boot))
        connect = sitl.connect
        if losses is not None:
            relay = Relay(sitl.connect, losses)
            stack.enter_context(relay)
            connect = relay.connect
        obs = Observer(sitl.observer_url, sysid=sitl.sysid)
        mocap = None
        try:
            obs.wait(lambda o: "HEARTBEAT" in o.last, 30, "a heartbeat")
            obs.request("LOCAL_POSITION_NED", 50)  # the estimate, on this link too (ArduPilot's rates are per link)
            mocap = MocapStandin(obs, kind, udp_port if not gps else free_udp_port(), speedup, **standin)
            pose = () if gps else ("--vehicle-pose", f"lps:127.0.0.1:{udp_port}", f"--pose-origin={ORIGIN[kind]}")
            flight = gcs("--connect", connect, *sitl.failsafe_flags, "--sysid", str(sitl.sysid), "--mission",
                         str(MISSION_DIR / f"{mission}.yaml"), "--speedup", str(speedup), "--alt-offset",
                         str(SITL_ALT_OFFSET_M[kind]), *pose, *flags, log_dir=tmp_path)
            out.apart_m, stopped_at = [], None
            deadline = time.monotonic() + 400 + 1000 / speedup
            while flight.poll() is None:
                assert time.monotonic() < deadline, "the flight did not end"
                lp = obs.last.get("LOCAL_POSITION_NED")
                truth = mocap.truth_enu()
                if lp is not None and obs.armed and truth[2] > 0.2 and stopped_at is None:
                    e, n, _ = truth
                    out.apart_m.append(math.hypot(lp.y - e, lp.x - n))
                    out.apart_at_ms.append(lp.time_boot_ms)
                    out.truth_from_home_m = max(out.truth_from_home_m, math.hypot(e, n))
                if out.at_land is None and obs.last["HEARTBEAT"].custom_mode == LAND_MODE[kind] and out.apart_m:
                    out.at_land = (max(out.apart_m), out.truth_from_home_m)
                if losses is not None and not losses.on and rows(tmp_path, mission) >= losses_after_rows:
                    losses.on = True
                    for name, value in (params_with_losses or {}).items():
                        obs.set_param(name, value)
                if stop_after_rows is not None and stopped_at is None and rows(tmp_path, mission) >= stop_after_rows:
                    mocap.stop()
                    stopped_at = time.monotonic()
                time.sleep(0.01)
            out.rc, out.summary, out.err = finish(flight)
            if stopped_at is not None:
                obs.wait(lambda o: not o.armed, 120, "the vehicle disarmed after its pose feed stopped")
                out.disarmed_after_s = time.monotonic() - stopped_at
                out.truth_up_m = mocap.truth_enu()[2]
                out.modes = list(obs.modes)
        finally:
            if mocap is not None:
                mocap.close()
            obs.close()
    return out


def rows(tmp_path: Path, mission: str) -> int:
    path = tmp_path / f"{mission}.csv"
    return path.read_text().count("\n") - 1 if path.exists() else 0


@dataclass
class StandinFlown:
    """A GPS-free flight on the second stand-in (``lps_standin``): apf-gcs's exit, summary and stderr, and the
    estimate's horizontal distance from the truth, airborne, each estimate paired with the newest truth."""

    rc: int
    summary: dict
    err: str
    apart_m: list
    standin_rc: int | None
    truth_rms_m: float | None = None  # the target's horizontal distance from the truth, RMS over the track


def truth_rms_m(csv_path: Path, truth: list[tuple[float, float, float]], from_s: float = 0.0) -> float | None:
    """The target's horizontal distance from the truth over a flight's CSV rows, RMS: each row's target against
    the truth interpolated at the wall time its position came in (``tx_mono_s`` less ``rx_to_tx_ms``; the
    stand-in's truth log is on the same monotonic clock). ``truth``: (wall s, east m, north m), in the pose's
    frame, the flight's own. ``from_s``: the rows from this track time on (the summary's ``window_from_s``, as its
    own RMS)."""
    import csv as csvlib

    import numpy as np

    if not csv_path.exists() or len(truth) < 2:
        return None
    with csv_path.open() as fh:
        rows = [(float(r["tx_mono_s"]) - float(r["rx_to_tx_ms"]) / 1000.0, float(r["target_e_m"]),
                 float(r["target_n_m"])) for r in csvlib.DictReader(fh) if float(r["t_s"]) >= from_s]
    tr = np.asarray(truth)
    t = np.asarray([r[0] for r in rows if tr[0, 0] <= r[0] <= tr[-1, 0]])
    if not len(t):
        return None
    target = np.asarray([r[1:] for r in rows if tr[0, 0] <= r[0] <= tr[-1, 0]])
    e, n = np.interp(t, tr[:, 0], tr[:, 1]), np.interp(t, tr[:, 0], tr[:, 2])
    return float(np.sqrt(np.mean((target[:, 0] - e) ** 2 + (target[:, 1] - n) ** 2)))


def fly_on_standin(kind: str, tmp_path: Path, udp_port: int, speedup: int, instance: int, *flags: str,
                   mission: str = "circle", standin: tuple[str, ...] = (),
                   params: dict[str, float] | None = None) -> StandinFlown:
    """One flight on the second stand-in (``_fly_on_standin``), flown again as ``fly_indoors``'s."""
    return once_more_if_unsound(kind, tmp_path, speedup, lambda at: _fly_on_standin(
        kind, tmp_path, udp_port, at, instance, *flags, mission=mission, standin=standin, params=params))


def _fly_on_standin(kind: str, tmp_path: Path, udp_port: int, speedup: int, instance: int, *flags: str,
                    mission: str = "circle", standin: tuple[str, ...] = (),
                    params: dict[str, float] | None = None) -> StandinFlown:
    """One GPS-free flight from a cold boot, the pose from the second stand-in's own process on its own link
    (ArduPilot: SERIAL1, apf-gcs having SERIAL0; PX4: the GCS link), in Motive's axes (``--pose-frame yup``).
    ``standin``: its flags (``--rate``, ``--latency``, ``--noise``, ``--burst``, ``--no-attitude``); ``params``:
    set over the documented file."""
    import subprocess
    import sys

    log = tmp_path / "standin.jsonl"
    with start(kind, speedup, instance, params=indoor_params(kind) | (params or {})) as sitl:
        truth_url = (f"tcp:127.0.0.1:{5760 + 10 * instance + 2}" if kind == "ardupilot"
                     else "udpin:127.0.0.1:14550")
        # the positioning system streams before apf-gcs starts, as the first stand-in's does (on PX4 the origin
        # goes with the first poses: docs/indoors.md); ArduPilot runs once apf-gcs has its SERIAL0
        proc = subprocess.Popen([sys.executable, "-m", "apf_gcs.testing.lps_standin", "--truth", truth_url,
                                 "--kind", kind, "--target-system", str(sitl.sysid), "--to",
                                 f"127.0.0.1:{udp_port}", "--speedup", str(speedup), "--log", str(log), *standin],
                                stdout=subprocess.DEVNULL, stderr=(tmp_path / "standin.err").open("w"))
        if kind == "px4":
            deadline = time.monotonic() + 30
            while not (log.exists() and '"truth"' in log.read_text()):
                assert time.monotonic() < deadline and proc.poll() is None, "the stand-in never read the truth"
                time.sleep(0.05)
        flight = gcs("--connect", sitl.connect, *sitl.failsafe_flags, "--sysid", str(sitl.sysid), "--mission",
                     str(MISSION_DIR / f"{mission}.yaml"), "--speedup", str(speedup), "--alt-offset",
                     str(SITL_ALT_OFFSET_M[kind]), "--vehicle-pose", f"lps:127.0.0.1:{udp_port}",
                     "--pose-frame", "yup", f"--pose-origin={ORIGIN[kind]}", *flags, log_dir=tmp_path)
        try:
            rc, summary, err = finish(flight, timeout_s=400 + 1000 / speedup)
        finally:
            proc.terminate()
            try:
                standin_rc: int | None = proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                standin_rc = None
    apart, truth, truths = [], None, []
    for line in log.read_text().splitlines() if log.exists() else ():
        rec = json.loads(line)
        if "truth" in rec:
            truth = rec["truth"]
            truths.append((rec["wall_s"], truth[0], truth[1]))
        elif truth is not None and truth[2] > 0.2:
            est = rec["estimate"]
            apart.append(math.hypot(est[0] - truth[0], est[1] - truth[1]))
    window = (summary or {}).get("window_from_s", 0.0)
    return StandinFlown(rc, summary, err, apart, standin_rc, truth_rms_m(tmp_path / f"{mission}.csv", truths, window))
