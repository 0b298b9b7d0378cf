"""docs/extending.md, as written: its SMART_RTL end, registered and flown by the machine against the fake vehicle."""

import pytest

from apf_gcs.flight.machine import Flight, Phase
from apf_gcs.flight.phases.end import END_PHASES
from apf_gcs.testing.docblocks import python_blocks, run_block
from apf_gcs.testing.fakevehicle import FakeVehicle, StillTarget, config, fly


@pytest.fixture
def smart_rtl():
    blocks = python_blocks("extending.md", "## A new end action: ArduPilot's SMART_RTL")
    assert len(blocks) == 1
    try:
        yield run_block(blocks[0])["EndSmartRtl"]
    finally:
        END_PHASES.pop("smart-rtl", None)


@pytest.mark.parametrize("kind, mode", [("ardupilot", "SMART_RTL"), ("px4", "RTL")])
def test_that_the_pages_smart_rtl_end_hands_the_vehicle_to_that_mode(smart_rtl, kind, mode):
    assert END_PHASES["smart-rtl"] is smart_rtl
    v = FakeVehicle(kind)
    f = fly(Flight(config(end_action="smart-rtl"), StillTarget()), v, speedup=10)
    assert f.outcome.exit_code == 0 and f.outcome.reason == "mission complete", f.outcome
    assert f.phase is Phase.DONE and v.armed and v.mode == v.profile.mode_number(mode)
    assert not f.stats["end_action_failed"]
