"""Which vehicle and which bridge make each autopilot apf-sim can behave as."""

from __future__ import annotations

from .bridge import Bridge
from .px4 import PX4Bridge, PX4Vehicle
from .vehicle import Vehicle

AUTOPILOTS = ("ardupilot", "px4")
VEHICLES: dict[str, type[Vehicle]] = {"ardupilot": Vehicle, "px4": PX4Vehicle}
BRIDGES: dict[str, type[Bridge]] = {"ardupilot": Bridge, "px4": PX4Bridge}


def make_vehicle(autopilot: str = "ardupilot", **kwargs) -> Vehicle:
    """The simulated vehicle behaving as ``autopilot`` (ardupilot | px4)."""
    if autopilot not in VEHICLES:
        raise ValueError(f"autopilot must be one of {', '.join(AUTOPILOTS)}, got {autopilot!r}")
    return VEHICLES[autopilot](**kwargs)


def make_bridge(vehicle: Vehicle, url: str, **kwargs) -> Bridge:
    """The bridge that presents ``vehicle`` as its autopilot does."""
    return BRIDGES[vehicle.autopilot](vehicle, url, **kwargs)
