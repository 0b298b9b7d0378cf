"""The suite, by tier (a folder each):

* ``unit/``: pure code (the law, frames, missions, options, the models, the
  parsers), with property tests for what reads bytes;
* ``contract/``: the flight machine and apf-sim's vehicle in-process, against
  spec'd fakes on virtual clocks (``apf_gcs.testing.fakevehicle``);
* ``loopback/``: real processes on 127.0.0.1, apf-gcs against apf-sim (marked
  ``integration``);
* ``sitl/``: real autopilots, ArduCopter SITL and PX4 SITL, from a cold boot
  (marked ``sitl`` and ``integration``); skipped, with where they were looked
  for, when they are not found.

Fixtures: ``udp_port`` (a free loopback port), ``apf_sim`` (a standalone apf-sim
and a pymavlink client of it), ``need_sitl`` (skip unless that SITL is here).
"""

from __future__ import annotations

import json
import os
from collections import defaultdict
from pathlib import Path

import pytest

from apf_gcs.testing.procs import free_udp_port
from apf_gcs.testing.simclient import running_sim
from apf_gcs.testing.sitl import ardupilot_binary, px4_start, why_missing

TIER_MARKS = {"loopback": ("integration",), "sitl": ("sitl", "integration")}


def pytest_collection_modifyitems(config, items):
    for item in items:
        tier = Path(str(item.fspath)).parent.name
        for mark in TIER_MARKS.get(tier, ()):
            item.add_marker(getattr(pytest.mark, mark))
        if tier == "sitl":  # under pytest-xdist's --dist loadgroup, one worker flies them all, one at a time:
            # their SITL instances have fixed ports, and every PX4 instance sends to the one GCS port 14550. (Two
            # groups, ArduPilot's and PX4's, on three workers took 8 min, but a loaded machine failed 5 of them)
            item.add_marker(pytest.mark.xdist_group("sitl"))


# APF_DURATIONS=FILE: each test's time (setup, call and teardown) and the worker that ran it, written there at the
# session's end (benchmarks/perf/suite_time.py sums them by tier and by worker)
_DURATIONS: defaultdict[str, dict] = defaultdict(lambda: {"s": 0.0, "worker": None})


def pytest_runtest_logreport(report):
    if os.environ.get("APF_DURATIONS"):
        entry = _DURATIONS[report.nodeid]
        entry["s"] += report.duration
        entry["worker"] = getattr(getattr(report, "node", None), "gateway", None) and report.node.gateway.id


def pytest_sessionfinish(session):
    if (path := os.environ.get("APF_DURATIONS")) and not hasattr(session.config, "workerinput"):  # the controller
        Path(path).write_text(json.dumps({k: {"s": round(v["s"], 3), "worker": v["worker"]}
                                          for k, v in _DURATIONS.items()}, indent=1))


@pytest.fixture()
def udp_port() -> int:
    """A loopback UDP port that nothing is bound to."""
    return free_udp_port()


@pytest.fixture()
def apf_sim():
    """Start a standalone apf-sim (``apf_sim(*args)``), ready at once, with a pymavlink client; stopped after."""
    started = []

    def start(*args: str, **kwargs):
        cm = running_sim(*args, **kwargs)
        started.append(cm)
        return cm.__enter__()

    yield start
    for cm in reversed(started):
        cm.__exit__(None, None, None)


@pytest.fixture()
def need_sitl():
    """``need_sitl("ardupilot" | "px4")``: skip the test, saying where it looked, unless that SITL is found."""
    def need(kind: str) -> None:
        found = ardupilot_binary() if kind == "ardupilot" else px4_start()
        if found is None:
            pytest.skip(why_missing(kind))
    return need
