"""pymavlink, imported once: MAVLink 2, ArduPilot's dialect (a superset of common.xml).

This is the only module of the project that imports pymavlink. ``MAVLINK20`` is
set here, before the import, so every parser and packer of the process speaks
MAVLink 2; everything else takes ``mavutil`` and ``mavlink`` (the generated
dialect: its messages, enums and constants) from here.

The conventions that are numbers on the wire come from pymavlink's own tables,
never from numbers written in this project:

* ArduCopter's mode numbers (``mavutil.mode_mapping_acm``);
* PX4's modes (``mavutil.px4_map``): HEARTBEAT.custom_mode packs the main mode
  in bits 16-23 and the sub-mode in bits 24-31, written once here
  (:func:`px4_custom_mode`, :func:`px4_unpack`).
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink
DIALECT = "ardupilotmega"

ARDUCOPTER_MODES: dict[str, int] = {name: number for number, name in mavutil.mode_mapping_acm.items()}


def connect(url: str, **kwargs):
    """A pymavlink connection (any connection string) in this dialect."""
    return mavutil.mavlink_connection(url, dialect=DIALECT, **kwargs)


def dataflash(path: str):
    """An ArduPilot dataflash log (.BIN) read with pymavlink's own reader: ``recv_match(type=[...])``."""
    from pymavlink import DFReader

    return DFReader.DFReader_binary(path)


def px4_main_sub(name: str) -> tuple[int, int]:
    """(main mode, sub-mode) of a PX4 mode name of pymavlink's ``px4_map`` (OFFBOARD, LOITER, LAND, ...)."""
    _, main, sub = mavutil.px4_map[name]
    return main, sub


def px4_custom_mode(main: int, sub: int) -> int:
    """PX4's HEARTBEAT custom_mode: the main mode in bits 16-23, the sub-mode in bits 24-31."""
    return (main << 16) | (sub << 24)


def px4_unpack(custom_mode: int) -> tuple[int, int]:
    """(main mode, sub-mode) of a PX4 HEARTBEAT custom_mode."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def px4_mode_name(custom_mode: int) -> str | None:
    """The PX4 mode name of a custom_mode (None if pymavlink does not know it)."""
    name = mavutil.interpret_px4_mode(0, custom_mode)
    return name if name and not name.startswith("Unknown") else None
