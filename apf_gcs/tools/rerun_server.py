"""Rerun's own program, beside apf-gcs: ``--view web``'s viewer server (a relay and the bundled web viewer, a
process of its own that ends with ours) and the compaction that gives ``flight.rrd`` its footer."""

from __future__ import annotations

import atexit
import contextlib
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

from apf_gcs.core.errors import ConfigError

# what the viewer's relay keeps of the stream for a viewer that connects late (the oldest goes first; a viewer
# connected from the start has every frame, and flight.rrd the whole flight). --view web's relay is a process of
# its own: its memory is not apf-gcs's (an in-process relay grew apf-gcs by 90 MB per 10 minutes, whatever this)
RELAY_MEMORY = "64MiB"
SERVER_START_S = 20.0  # the longest --view web waits for its viewer server to listen
OPTIMIZE_S = 60.0  # the longest the end of a flight waits for flight.rrd's compaction


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


# the viewer server's launcher: it asks the kernel to end it when apf-gcs ends (Linux's parent-death signal, which
# an exec keeps), then becomes Rerun's own program
LAUNCH = ("import ctypes, os, signal, sys\n"
          "try:\n    ctypes.CDLL(None).prctl(1, signal.SIGTERM)\nexcept Exception:\n    pass\n"
          "os.execv(sys.argv[1], sys.argv[1:])")


def rerun_exe() -> str:
    """Rerun's own program, as the SDK's package ships it."""
    import rerun_cli  # type: ignore[import-untyped]

    return str(Path(rerun_cli.__file__).parent / ("rerun.exe" if sys.platform.startswith("win") else "rerun"))


def finish_rrd(path: Path, timeout_s: float = OPTIMIZE_S) -> bool:
    """The flight's ``flight.rrd``, written without a footer, compacted and given one once the flight has ended
    (``rerun rrd optimize``: a 10 s flight's 111 chunks became 14, in 35 ms): random access, and ``rerun rrd
    verify``, want it. False where it could not be (the file is then kept as written: still a whole RRD)."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        done = subprocess.run([rerun_exe(), "rrd", "optimize", str(path), "-o", str(tmp)], stdin=subprocess.DEVNULL,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=timeout_s)
        if done.returncode == 0 and tmp.exists() and tmp.stat().st_size > 0:
            os.replace(tmp, path)
            return True
    except (OSError, subprocess.SubprocessError):
        pass
    with contextlib.suppress(OSError):
        tmp.unlink()
    return False


def serve_web(bind: str, port: int, web_port: int) -> subprocess.Popen:
    """Rerun's relay (gRPC on ``port``, keeping RELAY_MEMORY of the stream for late viewers) and its bundled web
    viewer (HTTP on ``web_port``), as their own process, which ends with ours (at exit, or by the kernel if we
    are killed). Returns once the relay listens, within SERVER_START_S."""
    cmd = [rerun_exe(), "--serve-web", "--bind", bind, "--port", str(port), "--web-viewer-port", str(web_port),
           "--server-memory-limit", RELAY_MEMORY]
    proc = subprocess.Popen([sys.executable, "-c", LAUNCH, *cmd], stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    atexit.register(stop_server, proc)
    deadline = time.monotonic() + SERVER_START_S
    while time.monotonic() < deadline and proc.poll() is None:
        with contextlib.suppress(OSError), socket.create_connection((bind, port), timeout=0.5):
            return proc
        time.sleep(0.1)
    stop_server(proc)
    raise ConfigError(f"--view web: Rerun's viewer server did not listen on {bind}:{port} within "
                      f"{SERVER_START_S:g} s" + (f" (it exited {proc.returncode})" if proc.returncode else ""))


def stop_server(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
