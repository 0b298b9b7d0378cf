"""Real autopilots as test peers: ArduCopter SITL and PX4 SITL (SIH).

They are not part of the project. Found through an environment variable,
falling back to ``../shared`` beside the repository:

* ``APF_ARDUPILOT_SITL``: the ``arducopter`` binary (its folder's ``start.sh``
  is used when there is one, as in ../shared/ardupilot-sitl/);
* ``APF_PX4_SITL``: PX4's ``start.sh``, or the folder holding it.

Each start is a cold boot in a fresh working directory. ArduCopter boots at
``BOOT_SPEEDUP`` until it is ready to arm (its EKF takes about 44 s of its own
time to use the GPS), then runs at the test's speed-up (SIM_SPEEDUP): the same
boot on the vehicle's clock, in a fifth of the wall time. A test that watches
the boot itself (``watch_boot``) runs it at the test's speed-up.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import subprocess
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from apf_gcs.core.frames import geodetic_to_ned
from apf_gcs.mavlink.dialect import connect, mavutil

ROOT = Path(__file__).resolve().parents[2]  # the repository (this file is apf_gcs/testing/sitl.py)
SHARED = ROOT.parent / "shared"


def ardupilot_binary() -> Path | None:
    env = os.environ.get("APF_ARDUPILOT_SITL")
    path = Path(env) if env else SHARED / "ardupilot-sitl" / "arducopter"
    return path if path.is_file() and os.access(path, os.X_OK) else None


def px4_start() -> Path | None:
    env = os.environ.get("APF_PX4_SITL")
    path = Path(env) if env else SHARED / "px4-sitl"
    if path.is_dir():
        path = path / "start.sh"
    return path if path.is_file() else None


def why_missing(kind: str) -> str:
    if kind == "ardupilot":
        where = os.environ.get("APF_ARDUPILOT_SITL") or SHARED / "ardupilot-sitl" / "arducopter"
        return f"no ArduCopter SITL at {where} (set APF_ARDUPILOT_SITL to an arducopter binary)"
    where = os.environ.get("APF_PX4_SITL") or SHARED / "px4-sitl"
    return f"no PX4 SITL at {where} (set APF_PX4_SITL to its start.sh)"


class Sitl:
    """A running SITL: its process, where apf-gcs connects, and where an observer can."""

    def __init__(self, kind: str, proc: subprocess.Popen, connect: str, observer: str, log: Path, sysid: int,
                 speedup: int) -> None:
        self.kind, self.proc, self.connect, self.observer_url, self.log = kind, proc, connect, observer, log
        self.speedup = speedup
        self.sysid = sysid  # PX4's instance N is system N + 1

    @property
    def failsafe_flags(self) -> tuple[str, ...]:
        """What attitude output needs of this autopilot (flight/phases/failsafes.py), as a user gives it:
        ArduCopter's GUID_TIMEOUT (3 s) set to the bound, 0.5 s of vehicle time at any speed-up; PX4 SITL's
        COM_OF_LOSS_T kept, which its start-up scripts scale to a wall second at any speed-up (the bound is raised
        to that wall second: at half of it a loaded machine's stall of our process would be PX4's failsafe, and
        this tier is no test of the machine)."""
        return ("--set-failsafe-params",) if self.kind == "ardupilot" else ("--failsafe-timeout", "1")

    @property
    def workdir(self) -> Path | None:
        """The SITL's own working folder (each start.sh makes one: ArduPilot's eeprom.bin and logs/, PX4's
        rootfs), as it printed it."""
        import re

        m = re.search(r"workdir (\S+)", self.log.read_text(errors="replace")) if self.log.exists() else None
        return Path(m.group(1)) if m else None

    def dataflash(self) -> Path | None:
        """ArduPilot's newest dataflash log (logs/*.BIN: SIM, the simulator's truth; XKF1), once stopped."""
        logs = sorted((self.workdir / "logs").glob("*.BIN")) if self.workdir is not None else []
        return logs[-1] if logs else None

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(10)


@contextlib.contextmanager
def start(kind: str, speedup: int, instance: int, observer: bool = False, params: dict[str, float] | None = None,
          home: tuple[float, float, float] | None = None, sysid: int | None = None, watch_boot: bool = False):
    """Start a SITL. ArduPilot does not run until a client connects to SERIAL0:
    apf-gcs does (``connect``), or with ``observer`` the test does, and apf-gcs
    takes SERIAL1. PX4's offboard link is apf-gcs's; its GCS link (UDP 14550)
    is the observer's. ``params``: set at boot (ArduPilot: a second defaults file
    beside copter.parm; PX4: its PX4_PARAM_<NAME> environment variables); ``home``:
    where it boots, (lat, lon, alt MSL) (ArduPilot: --home; PX4: PX4_HOME_LAT/LON/ALT); ``sysid``: ArduPilot's
    MAVLink system id (--sysid: MAV_SYSID, SYSID_THISMAV before 4.7; PX4's is its instance + 1). ArduPilot boots at
    ``BOOT_SPEEDUP`` until ready (``boot_until_ready``) unless ``watch_boot`` (or when it boots without a GPS: its
    readiness then needs the external pose, which only the flight sends)."""
    logdir = Path(tempfile.mkdtemp(prefix=f"apf-{kind}-"))
    fast = kind == "ardupilot" and not watch_boot and (params or {}).get("SIM_GPS1_ENABLE", 1) != 0
    boot = BOOT_SPEEDUP if fast else speedup
    log = logdir / "sitl.log"
    out = log.open("w")
    env = dict(os.environ)
    if kind == "ardupilot":
        binary = ardupilot_binary()
        if binary is None:
            raise FileNotFoundError(why_missing("ardupilot"))
        script = binary.parent / "start.sh"
        extra: list[str] = []
        if params:
            defaults = logdir / "extra.parm"
            defaults.write_text("".join(f"{name} {value:g}\n" for name, value in params.items()))
            extra = ["--defaults", f"{binary.parent / 'copter.parm'},{defaults}"]  # the last --defaults wins
        if home is not None:  # (the last --home wins; heading 353 deg, as start.sh's)
            extra += ["--home", ",".join(f"{x:.9f}" for x in home) + ",353"]
        if sysid is not None:
            extra += ["--sysid", str(sysid)]
        cmd = [str(script), str(boot), str(instance), *extra] if script.exists() else [
            str(binary), "--model", "+", "--speedup", str(boot), "-I", str(instance), "-w",
            "--home", "-35.363261,149.165230,584,353", *extra]
        base = 5760 + 10 * instance
        # SERIAL1 (base + 2) is the ship simulator's own when it is on: apf-gcs then takes SERIAL2
        beside = 3 if (params or {}).get("SIM_SHIP_ENABLE") else 2
        connect = f"tcp:127.0.0.1:{base + beside}" if observer else f"tcp:127.0.0.1:{base}"
        obs = f"tcp:127.0.0.1:{base}"
    else:
        cmd = [str(px4_start()), str(speedup), str(instance)]
        connect, obs = f"udpin:127.0.0.1:{14540 + instance}", "udpin:127.0.0.1:14550"
        env.update({f"PX4_PARAM_{name}": f"{value:g}" for name, value in (params or {}).items()})
        if home is not None:
            env.update(PX4_HOME_LAT=f"{home[0]:.9f}", PX4_HOME_LON=f"{home[1]:.9f}", PX4_HOME_ALT=f"{home[2]:.3f}")
    proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, cwd=logdir,
                            start_new_session=True, env=env)
    sitl = Sitl(kind, proc, connect, obs, log, (sysid or 1) if kind == "ardupilot" else instance + 1, speedup)
    clean = False
    try:
        if kind == "ardupilot":
            wait_listening(5760 + 10 * instance, proc)
            if fast:
                boot_until_ready(f"tcp:127.0.0.1:{5760 + 10 * instance}", sitl.sysid, speedup)
        yield sitl
        clean = True  # (not reached when the with's body raised: its log is kept, for the failure's reader)
    finally:
        sitl.stop()
        out.close()
        if (work := sitl.workdir) is not None and work.name.startswith(("arducopter-sitl.", "px4-sitl.")):
            shutil.rmtree(work, ignore_errors=True)  # its eeprom, logs and dataflash: read them inside the with
        if clean:
            shutil.rmtree(logdir, ignore_errors=True)


BOOT_SPEEDUP = 50  # ArduCopter SITL on the ground, on one loaded core: it runs as fast as it can up to this
BOOT_TIMEOUT_S = 60.0  # wall seconds (about 2 at an idle machine's speed)


def boot_until_ready(url: str, sysid: int, speedup: int) -> None:
    """On a link of its own (SERIAL0, closed after), until ArduCopter is ready to arm as the flight's Ready phase
    judges it (STANDBY, the pre-arm bit, LOCAL_POSITION_NED, the EKF's absolute position), then SIM_SPEEDUP to
    ``speedup``, read back."""
    obs = Observer(url, sysid)
    try:
        obs.wait(lambda o: "HEARTBEAT" in o.last, BOOT_TIMEOUT_S, "a heartbeat")
        for name in ("SYS_STATUS", "LOCAL_POSITION_NED", "EKF_STATUS_REPORT"):
            obs.request(name, 10)

        def ready(o: Observer) -> bool:
            m = o.last
            return all(k in m for k in ("SYS_STATUS", "LOCAL_POSITION_NED", "EKF_STATUS_REPORT")) and (
                m["HEARTBEAT"].system_status == mavutil.mavlink.MAV_STATE_STANDBY
                and m["SYS_STATUS"].onboard_control_sensors_health & mavutil.mavlink.MAV_SYS_STATUS_PREARM_CHECK
                and m["EKF_STATUS_REPORT"].flags & mavutil.mavlink.EKF_POS_HORIZ_ABS)
        obs.wait(ready, BOOT_TIMEOUT_S, f"ArduCopter ready to arm at speed-up {BOOT_SPEEDUP}")

        def slowed(o: Observer) -> bool:
            p = o.last.get("PARAM_VALUE")
            if p is not None and p.param_id == "SIM_SPEEDUP" and p.param_value == speedup:
                return True
            o.set_param("SIM_SPEEDUP", speedup)
            time.sleep(0.1)
            return False
        obs.wait(slowed, 10, f"SIM_SPEEDUP {speedup} read back")
    finally:
        obs.close()


STARVED = ("No valid data from",)  # PX4 SIH's sensors missed their deadlines: the machine was too busy


def starved(sitl: Sitl) -> bool:
    """Did the SITL itself break down (its simulator starved of CPU), whatever apf-gcs did?"""
    return sitl.kind == "px4" and any(s in sitl.log.read_text(errors="replace") for s in STARVED)


def flown(kind: str, speedup: int, instance: int, fly, observer: bool = False, params: dict[str, float] | None = None,
          watch_boot: bool = False):
    """``fly(sitl)`` against a fresh SITL; if the SITL itself starved (PX4 SIH on a
    loaded machine), or apf-gcs said its own schedule slipped (exit 14: a loaded machine's
    late periods, no measurement), once more on a fresh one at half the speed-up, saying so.
    Returns what ``fly`` returned."""
    for attempt in (1, 2):
        with start(kind, speedup, instance, observer, params, watch_boot=watch_boot) as sitl:
            result = fly(sitl)
            broke = starved(sitl)  # (its log goes with it)
        why = (f"its log: {STARVED[0]!r}" if broke else
               "apf-gcs's schedule slipped, exit 14" if slipped(result) else None)
        if attempt == 1 and why is not None:
            print(f"{kind} SITL at speed-up {speedup}: the machine was too busy ({why}): flying again on a fresh "
                  f"one at {max(1, speedup // 2)}")
            speedup = max(1, speedup // 2)
            continue
        return result
    raise AssertionError("unreachable")


def slipped(result: Any) -> bool:
    """Is a flight's result (``finish``'s (exit code, summary, stderr), or an object with its ``rc``) a slipped
    schedule's (exit 14)?"""
    rc = result[0] if isinstance(result, tuple) and result else getattr(result, "rc", None)
    return rc == 14


def said_slipped(result: tuple) -> bool:
    """Did a flight's summary say its schedule slipped, whatever else ended it (a flight's ``schedule``, or any
    of a formation's vehicles')? For a test whose flight should end otherwise (a lost target's exit 6), and is
    no measurement then; not for one whose own stall is the point."""
    summary = result[1] if len(result) > 1 and isinstance(result[1], dict) else {}
    return slipped(result) or bool((summary.get("schedule") or {}).get("slipped") or summary.get("schedule_slipped"))


def wait_listening(port: int, proc: subprocess.Popen, timeout_s: float = 30.0) -> None:
    """Until the SITL's TCP port accepts (its readiness signal), or it died."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert proc.poll() is None, "the SITL exited at start"
        for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            if state == "0A" and int(local.split(":")[1], 16) == port:
                return
        time.sleep(0.02)
    raise AssertionError(f"nothing listened on TCP {port} within {timeout_s} s")


class Observer:
    """A second MAVLink client (a pilot's ground station): it keeps reading in a
    thread, remembers the newest message of each type, and can send."""

    def __init__(self, url: str, sysid: int = 1, also: tuple[int, ...] = ()) -> None:
        self.conn = connect(url, source_system=250, source_component=190)
        self.sysid = sysid
        self.last: dict[str, Any] = {}
        self.others: dict[int, dict[str, Any]] = {n: {} for n in also}  # other systems' newest messages
        self.rx_s: dict[tuple[int, str], float] = {}  # when each (system, type) came last (monotonic)
        self.modes: list[int] = []  # the autopilot's custom_mode, each change
        self.armed_ever = False
        self._stop = False
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        last_hb = 0.0
        while not self._stop:
            if time.monotonic() - last_hb > 0.1:
                last_hb = time.monotonic()
                with contextlib.suppress(OSError):
                    self.conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID,
                                                 0, 0, 0)
            try:
                m = self.conn.recv_match(blocking=True, timeout=0.05)
            except OSError:
                continue
            if m is None:
                continue
            if m.get_srcSystem() in self.others:
                self.others[m.get_srcSystem()][m.get_type()] = m
                self.rx_s[(m.get_srcSystem(), m.get_type())] = time.monotonic()
            if m.get_srcSystem() != self.sysid:
                continue
            self.last[m.get_type()] = m
            self.rx_s[(self.sysid, m.get_type())] = time.monotonic()
            if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
                self.armed_ever |= bool(m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                if not self.modes or self.modes[-1] != m.custom_mode:
                    self.modes.append(m.custom_mode)

    @property
    def armed(self) -> bool:
        """The newest HEARTBEAT's armed flag."""
        return bool(self.last["HEARTBEAT"].base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    def request(self, name: str, hz: float, sysid: int | None = None) -> None:
        """Ask for a message on this link (ArduPilot keeps rates per link), of this system (default its own)."""
        msgid = getattr(mavutil.mavlink, f"MAVLINK_MSG_ID_{name}")
        self.conn.mav.command_long_send(sysid or self.sysid, 1, mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                        msgid, 1e6 / hz, 0, 0, 0, 0, 0)

    def set_param(self, name: str, value: float) -> None:
        self.conn.mav.param_set_send(self.sysid, 1, name.encode(), value, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)

    def wait(self, cond, timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while not cond(self):
            assert time.monotonic() < deadline, f"the observer did not see {what} within {timeout_s} s"
            time.sleep(0.02)

    def close(self) -> None:
        self._stop = True
        self._thread.join(2)
        self.conn.close()


TRUTH_MESSAGE = {"ardupilot": "SIM_STATE", "px4": "HIL_STATE_QUATERNION"}  # the simulators' own


class Truth:
    """The simulator's own position of the vehicle, horizontal metres from where it first was."""

    def __init__(self, obs: Observer, kind: str) -> None:
        self.obs, self.kind = obs, kind
        self.home: tuple[float, float] | None = None
        obs.request(TRUTH_MESSAGE[kind], 20)
        obs.wait(lambda o: TRUTH_MESSAGE[kind] in o.last, 30, f"the simulator's truth ({TRUTH_MESSAGE[kind]})")
        self.farthest_m = 0.0

    def distance_m(self) -> float:
        m = self.obs.last[TRUTH_MESSAGE[self.kind]]
        if self.kind == "px4":  # HIL_STATE_QUATERNION: degE7
            lat, lon = m.lat / 1e7, m.lon / 1e7
        elif getattr(m, "lat_int", 0):  # SIM_STATE's degE7 extension, when the build sends it
            lat, lon = m.lat_int / 1e7, m.lon_int / 1e7
        else:  # SIM_STATE's degrees
            lat, lon = m.lat, m.lon
        if self.home is None:
            self.home = (lat, lon)
        n, e, _ = geodetic_to_ned(lat, lon, 0.0, self.home[0], self.home[1], 0.0)
        d = math.hypot(n, e)
        self.farthest_m = max(self.farthest_m, d)
        return d

    def follow(self, until, timeout_s: float) -> None:
        """Keep the farthest distance up to date until ``until()`` or the timeout (an AssertionError)."""
        deadline = time.monotonic() + timeout_s
        while not until():
            self.distance_m()
            assert time.monotonic() < deadline, f"not within {timeout_s} s"
            time.sleep(0.02)
        self.distance_m()

    def watch(self, vehicle_s: float, speedup: float) -> None:
        """Follow it for this long of the vehicle's clock (its HEARTBEATs come once a second of it)."""
        beats, last = 0, self.obs.last["HEARTBEAT"]

        def counted() -> bool:
            nonlocal beats, last
            if self.obs.last["HEARTBEAT"] is not last:
                last, beats = self.obs.last["HEARTBEAT"], beats + 1
            return beats >= vehicle_s
        self.follow(counted, timeout_s=vehicle_s / speedup * 10 + 30)
