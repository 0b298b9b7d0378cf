"""The bundled apf-sim, as a process of its own: started sending to our port, its
drone where the mission's starts, signing with the flight's key; watched; stopped."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
from pathlib import Path

from apf_gcs.core.argtypes import show_speedup


# where a formation's bundled simulators are placed about (lat, lon, alt MSL): ArduPilot SITL's CMAC, as
# apf-sim's own default home (this package does not import the simulator's)
BUNDLED_HOME = (-35.363261, 149.165230, 584.0)


def start_bundled_sim(port: int, sysid: int, traj, speedup: float, sim_params: list[str], log_dir: Path,
                      key: bytes | None = None, home: tuple[float, float, float] | None = None,
                      model: str | None = None, lockstep: bool = False):
    """apf-sim sending to our port, its drone where the mission's drone starts, signing with ``key``;
    ``home``: its own (lat, lon, alt MSL), the origin of its local frame (a formation's vehicles each have one);
    ``model``: what flies (apf-sim's --model; default its AR Drone); ``lockstep``: each of its steps waits for
    our answer (``--speedup`` then a cap, ``inf`` none)."""
    start = traj.drone_start_m if traj else (0.0, 0.0, 0.0)
    cmd = [sys.executable, "-m", "apf_sim", "--mavlink", f"udpout:127.0.0.1:{port}", "--speedup", show_speedup(speedup),
           *(["--lockstep"] if lockstep else []),
           "--sysid", str(sysid), "--start-at", ",".join(f"{x:g}" for x in start),
           "--start-yaw", "90",  # facing east: ENU yaw 0, as the offline loop starts
           "--exit-with-parent"]
    if home is not None:
        cmd.append("--home=" + ",".join(f"{x:.9f}" for x in home))  # (a latitude may start with "-")
    if model is not None:
        cmd += ["--model", model]
    for item in sim_params:
        cmd += ["--param", item]
    log_dir.mkdir(parents=True, exist_ok=True)
    if key is not None:
        key_path = log_dir / "bundled-sim.key"
        fd = os.open(key_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)  # ours alone to read
        with os.fdopen(fd, "wb") as f:
            f.write(key)
        cmd += ["--signing-key", str(key_path)]
    err = (log_dir / "apf-sim.log").open("w")
    # its own session: a Ctrl-C in the terminal reaches apf-gcs only, which then
    # ends the flight properly and stops the simulator itself
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, stdin=subprocess.DEVNULL,
                            start_new_session=True, env={**os.environ, "APF_PARENT_PID": str(os.getpid())})


def sim_exit_reason(proc, log: Path) -> str | None:
    """None while the bundled simulator runs; else why it stopped (its last line)."""
    if proc.poll() is None:
        return None
    lines = log.read_text(errors="replace").strip().splitlines() if log.exists() else []
    return f"the bundled apf-sim exited with code {proc.returncode}" + (f": {lines[-1]}" if lines else "")


def stop_process(proc, timeout_s: float = 5.0) -> None:
    if proc.poll() is None:
        proc.terminate()
        with contextlib.suppress(ProcessLookupError):  # (a stopped one, SIGSTOP, handles the TERM once resumed)
            proc.send_signal(signal.SIGCONT)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(timeout_s)
