"""apf-gcs: a MAVLink companion controller that makes a quadcopter follow a
moving target with the artificial-potential-field law of Kownacki (Sensors
2024, 24, 1343).

The public API, for scripts and notebooks::

    from apf_gcs import LawParams, load_mission, simulate, track, fly

    traj = load_mission("missions/circle.yaml")
    print(simulate(traj, LawParams(k_yaw=1.5)).metrics.rms_error_m)   # offline
    summary = await fly("missions/circle.yaml", speedup=20)             # a live flight

``fly`` is a coroutine: ``await`` it inside a running event loop (a Jupyter
cell), or ``asyncio.run(fly(...))`` in a script. Names are loaded on first
use, so ``import apf_gcs`` stays light.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_EXPORTS = {
    "track": "core.law", "track_batch": "core.law", "LawParams": "core.law", "VehicleScales": "core.law",
    "LawOutput": "core.law", "simulate": "tools.offline", "simulate_batch": "tools.offline",
    "Metrics": "core.metrics", "load_mission": "core.mission", "compile_mission": "core.mission",
    "Trajectory": "core.mission", "fly": "tools.live", "FlightConfig": "flight.machine",
    "Flight": "flight.machine", "ApfError": "core.errors",
}
__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module 'apf_gcs' has no attribute {name!r}")
