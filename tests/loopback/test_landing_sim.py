"""A landing on apf-sim's moving deck (its ship, as ArduPilot SITL's: SIM_SHIP_*), through the bundled
simulator: apf-gcs follows the ship's beacon (system 17), lands on the deck and disarms; apf-sim's own
account (its stats line) says the vehicle then rode the deck, within its radius of the ship's centre."""

import pytest

from apf_gcs.testing.procs import finish, gcs, sim_stats

SHIP = ("SIM_SHIP_ENABLE=1", "SIM_SHIP_SPEED=0.5", "SIM_SHIP_PSIZE=40", "SIM_SHIP_DSIZE=0.75")


@pytest.mark.parametrize("law", ["paper", "preview"])
def test_that_apf_gcs_lands_on_apf_sims_moving_deck_and_the_deck_carries_it(tmp_path, law):
    params = [a for p in SHIP for a in ("--sim-param", p)]
    rc, summary, err = finish(gcs("--target", "mavlink:17", "--end", "land-on-target", "--duration", "20",
                                  "--pad-radius", "0.75", "--law", law, "--speedup", "10", *params,
                                  log_dir=tmp_path), timeout_s=180)
    assert rc == 0, err
    landing = summary["landing"]
    assert summary["end_reason"] == "landed on the target" and landing["result"] == "landed", landing
    assert landing["touchdown"]["error_m"] < 0.2 and summary["final_armed"] is False
    ship = sim_stats((tmp_path / "apf-sim.log").read_text())["ship"]
    assert ship["carried_s"] > 0.0 and ship["vehicle_offset_m"] <= 0.75, ship  # on the deck, riding it
    assert ship["speed_m_s"] == pytest.approx(0.5)
