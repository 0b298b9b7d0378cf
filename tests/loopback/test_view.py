"""Seeing a flight (tools/recording.py, tools/replay.py): every flight's log folder holds flight.rrd and
flight.mcap with the vehicle's pose for every CSV row; --view web serves Rerun's web viewer while it flies;
apf-gcs view replays a log folder, a CSV or a tlog into a recording that Rerun's own reader reads back."""

import re
import subprocess
import sys
import urllib.request
from collections import Counter

import pytest

from apf_gcs.testing.procs import MISSION_DIR, finish, gcs

pytestmark = pytest.mark.integration
pytest.importorskip("rerun", reason="the view extra (rerun-sdk) is not installed: pip install '.[view]'")


def rows_per_entity(path) -> Counter:
    from rerun.chunk import RrdReader

    counts: Counter = Counter()
    for chunk in RrdReader(path).stream().to_chunks():
        counts[str(chunk.entity_path)] += chunk.num_rows
    return counts


def event_texts(path) -> list[str]:
    """The text of every event (Rerun's TextLog) of a recording, as its own reader gives it back."""
    from rerun.chunk import RrdReader

    texts: list[str] = []
    for chunk in RrdReader(path).stream().to_chunks():
        if str(chunk.entity_path) == "/events":
            rb = chunk.to_record_batch()
            for name in rb.schema.names:
                if name.endswith("TextLog:text"):
                    texts += [t for row in rb.column(name).to_pylist() for t in row]
    return texts


def csv_rows(path) -> int:
    return path.read_text().count("\n") - 1


def test_a_flight_with_view_web_serves_the_viewer_and_its_rrd_has_every_rows_pose(tmp_path):
    proc = gcs("--mission", str(MISSION_DIR / "circle.yaml"), "--speedup", "4", "--duration", "25", "--view", "web",
               log_dir=tmp_path)
    url = None
    for line in proc.stderr:  # the URL is said before the flight takes off
        if (m := re.search(r"the live view: (http://\S+)", line)) is not None:
            url = m[1]
            break
    assert url is not None, "no URL said"
    page = urllib.request.urlopen(url.split("?")[0], timeout=10).read().decode(errors="replace")
    assert "<html" in page.lower() and "rerun" in page.lower(), page[:200]  # Rerun's web viewer, from here
    rc, summary, err = finish(proc)
    assert rc == 0, err
    assert summary["recording"]["dropped"] == 0 and summary["recording"]["url"] == url
    counts = rows_per_entity(tmp_path / "flight.rrd")
    rows = csv_rows(tmp_path / "circle.csv")
    # every track row's target, and the vehicle in each of them and in the take-off's and the end's positions
    assert rows > 100 and counts["/world/target"] == rows and counts["/world/vehicle"] > rows, (rows, counts)
    assert counts["/world/path"] == 1 and counts["/world/fence"] == 1 and counts["/events"] >= 2
    events = event_texts(tmp_path / "flight.rrd")  # what was said, the phases and modes, and the end
    assert {"phase: taking off", "phase: tracking", "mode: GUIDED", "the end: mission complete"} <= set(events), events
    from mcap.reader import make_reader

    with open(tmp_path / "flight.mcap", "rb") as fh:
        topics = Counter(channel.topic for _, channel, _ in make_reader(fh).iter_messages())
    assert topics["/vehicle/target"] == rows and topics["/vehicle/pose"] == counts["/world/vehicle"], (rows, topics)


def test_view_replays_a_log_folders_csv_and_a_tlog(tmp_path):
    rc, summary, err = finish(gcs("--mission", str(MISSION_DIR / "rectangle.yaml"), "--speedup", "max", "--duration",
                                  "30", log_dir=tmp_path / "flight", record=True))
    assert rc == 0, err
    rows = csv_rows(tmp_path / "flight" / "rectangle.csv")

    def view(*args):
        r = subprocess.run([sys.executable, "-m", "apf_gcs", "view", *args], capture_output=True, text=True,
                           timeout=120)
        assert r.returncode == 0, r.stderr
        return r.stdout

    flown = rows_per_entity(tmp_path / "flight" / "flight.rrd")  # recorded as it flew: the take-off too
    assert flown["/world/target"] == rows and flown["/world/vehicle"] > rows, (rows, flown)
    out = view(str(tmp_path / "flight"), "--out", str(tmp_path / "folder.rrd"))  # the folder: its flight.rrd
    assert str(tmp_path / "flight" / "flight.rrd") in out
    out = view(str(tmp_path / "flight" / "rectangle.csv"), "--out", str(tmp_path / "csv.rrd"))
    assert f"{rows} rows of" in out
    assert rows_per_entity(tmp_path / "csv.rrd")["/world/vehicle"] == rows
    out = view(str(tmp_path / "flight" / "flight.tlog"), "--out", str(tmp_path / "tlog.rrd"))
    counts = rows_per_entity(tmp_path / "tlog.rrd")
    assert counts["/world/vehicle"] > rows and counts["/world/setpoint"] >= rows, counts  # the vehicle's 50 Hz
    assert "LOCAL_POSITION_NED" in out and "SET_POSITION_TARGET_LOCAL_NED" in out
    r = subprocess.run([sys.executable, "-m", "apf_gcs", "view", str(tmp_path / "nothing.tlog")], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.strip().splitlines() == [f"apf-gcs: error: {tmp_path / 'nothing.tlog'}: "
                                                                     "no such file or folder"]


def test_a_formation_in_lockstep_at_max_records_every_row_of_every_vehicle(tmp_path):
    # the bundled simulators wait for apf-gcs, so the recording may wait for its worker: no frame is dropped
    # however fast the formation flies (a flight that a real vehicle paces drops frames instead, never setpoints)
    rc, summary, err = finish(gcs("formation", "figure_eight_three", "--speedup", "max", "--duration", "30",
                                  log_dir=tmp_path, record=True), timeout_s=300)
    assert rc == 0, err
    assert summary["recording"]["dropped"] == 0, summary["recording"]
    counts = rows_per_entity(tmp_path / "flight.rrd")
    for k in (1, 2, 3):
        rows = csv_rows(tmp_path / f"vehicle-{k}" / "figure_eight_three.csv")
        assert rows > 500 and counts[f"/world/vehicle-{k}/target"] == rows, (k, rows, counts)
        assert counts[f"/world/vehicle-{k}/vehicle"] > rows, (k, rows, counts)  # the take-off too


def test_simulate_records_its_run_and_view_web_serves_it_until_interrupted(tmp_path):
    import signal

    # started as a non-interactive shell's background job is (`cmd &`: SIGINT ignored, which Python keeps): it
    # stops on Ctrl-C all the same. (Without its own handler it served on: a suite started so failed here)
    proc = subprocess.Popen([sys.executable, "-m", "apf_gcs", "simulate", "circle", "--out", str(tmp_path / "run"),
                             "--view", "web"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    url = None
    for line in proc.stdout:  # said once the run is flown and recorded
        if (m := re.search(r"the view: (http://\S+)", line)) is not None:
            url = m[1]
            break
    assert url is not None, proc.stderr.read()
    page = urllib.request.urlopen(url.split("?")[0], timeout=10).read().decode(errors="replace")
    assert "<html" in page.lower() and "rerun" in page.lower(), page[:200]
    proc.send_signal(signal.SIGINT)  # serving until Ctrl-C
    try:
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:  # (not left serving on: its viewer server ends with it)
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    rows = csv_rows(tmp_path / "run" / "circle.csv")
    counts = rows_per_entity(tmp_path / "run" / "flight.rrd")
    assert rows > 1000 and counts["/world/vehicle"] == rows and counts["/world/path"] == 1, (rows, counts)
    r = subprocess.run([sys.executable, "-m", "apf_gcs", "simulate", "circle", "--end", "land-on-target", "--view",
                        "web"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.strip().splitlines() == [
        "apf-gcs: error: --view web: a single run's (not a landing's or a formation's, yet)"], r.stderr


def test_view_webs_server_ends_with_apf_gcs_even_when_it_is_killed(tmp_path):
    import signal
    import socket
    import time

    proc = gcs("--mission", str(MISSION_DIR / "circle.yaml"), "--speedup", "1", "--duration", "60", "--view", "web",
               log_dir=tmp_path)
    url = None
    for line in proc.stderr:
        if (m := re.search(r"the live view: (http://\S+)", line)) is not None:
            url = m[1]
            break
    assert url is not None, "no URL said"
    grpc_port = int(re.search(r"rerun\+http://[\d.]+:(\d+)/relay", url)[1])
    with socket.create_connection(("127.0.0.1", grpc_port), timeout=5):
        pass  # the viewer server listens, in its own process
    children = subprocess.run(["pgrep", "-P", str(proc.pid)], capture_output=True, text=True).stdout.split()
    proc.send_signal(signal.SIGKILL)  # no atexit: the kernel's parent-death signal must end it
    proc.communicate(timeout=30)
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            try:
                socket.create_connection(("127.0.0.1", grpc_port), timeout=1).close()
            except OSError:
                break  # gone
            time.sleep(0.2)
        else:
            raise AssertionError(f"the viewer server on port {grpc_port} outlived a killed apf-gcs")
    finally:  # (the bundled apf-sim, in lockstep, outlived a killed apf-gcs here: not this test's point, and no
        # process of a test may outlive it)
        for pid in children:
            subprocess.run(["kill", pid], capture_output=True)
