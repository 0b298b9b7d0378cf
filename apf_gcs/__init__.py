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
    "track": "law", "track_batch": "law", "LawParams": "law", "VehicleScales": "law", "LawOutput": "law",
    "simulate": "offline", "simulate_batch": "offline", "Metrics": "metrics",
    "load_mission": "mission", "compile_mission": "mission", "Trajectory": "mission",
    "fly": "live", "FlightConfig": "flight", "Flight": "flight", "ApfError": "errors",
}
__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module 'apf_gcs' has no attribute {name!r}")
