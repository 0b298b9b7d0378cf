"""apf-sim as a separate process, talked to with pymavlink alone (through the one
dialect module): a client that reads, commands, waits and stops it."""

from __future__ import annotations

import contextlib
import json
import signal
import subprocess
import sys
import time

from apf_gcs.mavlink.dialect import connect, mavlink


class Wire:
    """A file-like end for an in-process MAVLink sender (``mavlink.MAVLink(Wire())``): it parses what is
    written and keeps the frames."""

    def __init__(self) -> None:
        self.frames: list = []
        self.parser = mavlink.MAVLink(None)

    def write(self, buf) -> None:
        self.frames += self.parser.parse_buffer(bytes(buf)) or []


class Sim:
    def __init__(self, proc: subprocess.Popen, conn, sysid: int = 1) -> None:
        self.proc, self.conn, self.sysid = proc, conn, sysid
        self.stats: dict | None = None
        self.last: dict = {}  # the newest message of each type, kept by pump()

    def recv(self, kind: str | list[str], timeout_s: float = 5.0, cond=None):
        """The next message of that type (others are dropped), or AssertionError."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            m = self.conn.recv_match(type=kind, blocking=True, timeout=0.05)
            if m is not None and m.get_srcSystem() == self.sysid and (cond is None or cond(m)):
                return m
        raise AssertionError(f"no {kind} within {timeout_s} s")

    def command(self, cmd: int, *params: float, timeout_s: float = 5.0) -> int:
        p = list(params) + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(self.sysid, 1, cmd, 0, *p)
        return self.recv("COMMAND_ACK", timeout_s, cond=lambda m: m.command == cmd).result

    def set_mode(self, mode: int) -> int:
        return self.command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)

    def pump(self, seconds: float = 0.0) -> None:
        """Keep reading for ``seconds`` (at least until the queue is empty), noting the
        newest message of each type. Waiting without reading would overflow the
        socket's receive buffer (a few hundred datagrams) and lose the newest."""
        deadline = time.monotonic() + seconds
        while True:
            left = deadline - time.monotonic()
            m = self.conn.recv_match(blocking=left > 0, timeout=max(left, 0.0))
            if m is None:
                if left <= 0:
                    return
                continue
            if m.get_srcSystem() == self.sysid:
                self.last[m.get_type()] = m

    def latest(self, kind: str, timeout_s: float = 5.0):
        """The newest message of that type: drain what is queued, else wait for one."""
        self.last.pop(kind, None)
        self.pump()
        return self.last.get(kind) or self.recv(kind, timeout_s)

    def flush(self, quiet_s: float = 0.3) -> None:
        """Drop everything queued until the link has been quiet of replies for a moment."""
        deadline = time.monotonic() + 10 * quiet_s
        while time.monotonic() < deadline:
            m = self.conn.recv_match(type=["COMMAND_ACK", "PARAM_VALUE", "STATUSTEXT"], blocking=True,
                                     timeout=quiet_s)
            if m is None:
                return

    def position(self, timeout_s: float = 5.0):
        return self.latest("LOCAL_POSITION_NED", timeout_s)

    def attitude(self, timeout_s: float = 5.0):
        return self.latest("ATTITUDE", timeout_s)

    def wait(self, kind: str, cond, timeout_s: float):
        return self.recv(kind, timeout_s, cond)

    def sim_time_s(self) -> float:
        return self.position().time_boot_ms / 1000.0

    def take_off(self, alt_m: float = 1.5) -> None:
        assert self.set_mode(4) == mavlink.MAV_RESULT_ACCEPTED
        assert self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
        assert self.command(mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt_m) == mavlink.MAV_RESULT_ACCEPTED
        self.wait("LOCAL_POSITION_NED", lambda m: -m.z > alt_m - 0.1, 30)

    def stop(self, sig=signal.SIGTERM, timeout_s: float = 10.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            rc = self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            raise AssertionError("apf-sim did not stop on a signal") from None
        err = self.proc.stderr.read() if self.proc.stderr is not None else ""
        for line in err.splitlines():
            if line.startswith("apf-sim: stats "):
                self.stats = json.loads(line[len("apf-sim: stats "):])
        self.stderr = err
        return rc


READY_AT_ONCE = ("--param", "SIM_BOOT_S=0", "--param", "SIM_PREARM_S=0", "--param", "SIM_EKF_S=0")


@contextlib.contextmanager
def running_sim(*args: str, sysid: int = 1, ready_at_once: bool = True, signing_key: bytes | None = None):
    """A GCS socket bound to a free loopback port, and apf-sim sending to it.
    ``ready_at_once``: no boot, pre-arm or EKF wait (the tests of those turn it off).
    ``signing_key``: the GCS signs what it sends (apf-sim then needs ``--signing-key`` too)."""
    if ready_at_once:
        args = READY_AT_ONCE + args
    conn = connect("udpin:127.0.0.1:0", source_system=255, source_component=190)
    if signing_key is not None:
        conn.setup_signing(signing_key, sign_outgoing=True)
    port = conn.port.getsockname()[1]
    proc = subprocess.Popen([sys.executable, "-m", "apf_sim", "--mavlink", f"udpout:127.0.0.1:{port}",
                             "--sysid", str(sysid), *args], stderr=subprocess.PIPE, stdout=subprocess.DEVNULL,
                            text=True)
    sim = Sim(proc, conn, sysid)
    try:
        sim.recv("HEARTBEAT", 10.0)
        # now that the vehicle has spoken, the udpin socket knows where to send
        conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        yield sim
    finally:
        if proc.poll() is None:
            sim.stop()
        conn.close()
