"""The live view in a real browser: Debian's Chromium, headless, driven by Playwright for Python, loads the viewer
that ``--view web`` serves while a loopback flight flies, and shows the flight: a screenshot that is not blank and
that holds the flight's own colours in the 3-D view while it flies (they come only from the recording's stream).

The browser is the system's (``APF_CHROMIUM``, else ``/usr/bin/chromium``; ``.ci/run`` installs Debian's where it is
missing). ``APF_VIEW_SHOTS=DIR`` keeps the screenshots there (docs/viewing.md's come from this test)."""

from __future__ import annotations

import io
import os
import re
import shutil
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from apf_gcs.testing.procs import finish, gcs

pytestmark = pytest.mark.integration
pytest.importorskip("rerun", reason="the view extra (rerun-sdk) is not installed: pip install '.[view]'")
playwright = pytest.importorskip("playwright.sync_api", reason="Playwright for Python is not installed (the test "
                                                               "extra has it): pip install '.[test]'")
CHROMIUM = os.environ.get("APF_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
if not Path(CHROMIUM).exists():
    pytest.skip(f"no Chromium at {CHROMIUM} (APF_CHROMIUM, or Debian's: apt-get install chromium)",
                allow_module_level=True)

# as root, with the machine's closed network: no sandbox, no GPU (Rerun falls back to its software rasterizer),
# and none of Chromium's own connections
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
        "--disable-component-update", "--disable-sync"]
VIEWPORT = {"width": 1280, "height": 800}
SCENE = (slice(70, 740), slice(10, 750))  # the 3-D view's pixels (rows, columns) in the blueprint's layout
SHIP = ("SIM_SHIP_ENABLE=1", "SIM_SHIP_SPEED=0.5", "SIM_SHIP_PSIZE=40", "SIM_SHIP_DSIZE=0.75")
# the simulator ready at once: its boot's 15 s of wall time (the pre-arm checks, the EKF) are not this test's
READY = tuple(a for p in ("SIM_BOOT_S=0", "SIM_PREARM_S=0", "SIM_EKF_S=0") for a in ("--sim-param", p))
# the flight is interrupted (Ctrl-C: its end action, then exit 130) once a screenshot has shown it: the view is
# proven then. With APF_VIEW_SHOTS it flies to its end, for the docs' pictures of a whole flight
WHOLE = bool(os.environ.get("APF_VIEW_SHOTS"))
# long enough that no flight ends before the viewer is up, however long the browser takes to start it (a landing
# ends by itself: tracking 30 s first at speed-up 1, a fresh clone's suite once landed it before the viewer's
# canvas came, in 59 s); only for the docs' pictures does it fly the 30 s and land
TRACK_S = "30" if WHOLE else "600"
FLIGHTS = {
    "landing": ("--target", "mavlink:17", "--end", "land-on-target", "--duration", TRACK_S, "--pad-radius", "0.75",
                "--speedup", "1", *(a for p in SHIP for a in ("--sim-param", p)), *READY),
    "formation": ("formation", "figure_eight_three", "--speedup", "1", "--duration", "120" if WHOLE else "600",
                  *READY),
}


def shown(measure: tuple[float, int]) -> bool:
    """Does a screenshot (``coloured_pixels``) show the flight: not blank, and the flight's colours in the scene?"""
    spread, coloured = measure
    return spread > 10.0 and coloured > 500


def coloured_pixels(png: bytes) -> tuple[float, int]:
    """The screenshot's brightness spread (0-255), and how many pixels of the 3-D view are coloured (the UI and
    the grid are grey: colour is the flight's own: the vehicle, its trail, the target, the path, the fence)."""
    import matplotlib.image as mpimg

    rgb = (mpimg.imread(io.BytesIO(png), format="png")[..., :3] * 255.0).astype(np.int16)
    scene = rgb[SCENE]
    chroma = scene.max(axis=-1) - scene.min(axis=-1)
    return float(rgb.mean(axis=-1).std()), int((chroma > 60).sum())


@pytest.mark.parametrize("flight", list(FLIGHTS))
def test_headless_chromium_shows_the_flight_that_view_web_serves(tmp_path, flight):
    shots, interrupted, proc = [], False, None
    with playwright.sync_playwright() as pw:  # the browser is up before the flight starts: its start is no race
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        try:
            page = browser.new_page(viewport=VIEWPORT)
            proc = gcs(*FLIGHTS[flight], "--view", "web", log_dir=tmp_path)
            url = None
            deadline = time.monotonic() + 120
            for line in proc.stderr:  # the URL is said before the flight takes off
                if (m := re.search(r"the live view: (http://\S+)", line)) is not None:
                    url = m[1]
                    break
                assert time.monotonic() < deadline, "no URL said"
            assert url is not None, "no URL said"
            ended: list = []  # (rc, summary, stderr): read as the flight goes, so that its pipes never fill
            reader = threading.Thread(target=lambda: ended.append(finish(proc, timeout_s=400)), daemon=True)
            reader.start()
            page.goto(url, timeout=60_000)
            page.wait_for_selector("canvas", timeout=60_000)  # the viewer's WebAssembly app started
            while reader.is_alive() and time.monotonic() < deadline + 300:  # the flight's stream, as it comes
                png = page.screenshot()
                if proc.poll() is None:  # (one taken after the flight's end shows the viewer's lost connection)
                    shots.append((coloured_pixels(png), png))
                    if not WHOLE and shown(shots[-1][0]):
                        proc.send_signal(signal.SIGINT)
                        interrupted = True
                        break
                page.wait_for_timeout(1000)
        finally:
            browser.close()
            if proc is not None and (sys.exc_info()[0] is not None or not (interrupted or WHOLE)):
                proc.kill()  # the test failed, or no screenshot showed the flight in time: no flight is left behind
    reader.join(120)
    assert ended, "the flight did not end"
    rc, summary, err = ended[0]
    assert interrupted or WHOLE, "no screenshot showed the flight while it flew"
    assert rc == (130 if interrupted else 0), err
    assert summary["recording"]["url"] == url and summary["recording"]["dropped"] == 0, summary["recording"]
    assert shots, "no screenshot: the flight ended before the viewer had started"
    (spread, coloured), last = shots[-1]  # the flight's end, or nearly (a second before it)
    print(f"{flight}: {len(shots)} screenshots, coloured pixels in each {[c for (_, c), _ in shots]}; the last: "
          f"brightness spread {spread:.1f}")
    assert spread > 10.0, "the screenshot is blank"
    assert shown((spread, coloured)), "the 3-D view shows none of the flight: the viewer did not connect, or was " \
                                      "sent nothing"
    (tmp_path / f"{flight}.png").write_bytes(last)
    if os.environ.get("APF_VIEW_SHOTS"):
        keep = Path(os.environ["APF_VIEW_SHOTS"])
        keep.mkdir(parents=True, exist_ok=True)
        (keep / f"view-{flight}.png").write_bytes(last)
