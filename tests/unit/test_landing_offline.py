"""Offline landings (tools.landing_sim and ``simulate --end land-on-target``): the rigid body lands on a
pad that drives on and carries it, in wind and with a noisy, late pad feed; a landing that cannot meet its
gate fails, and says so, with exit 10."""

import json
import math

from apf_gcs.core.mission import compile_mission, load_mission
from apf_gcs.tools.cli import main
from apf_gcs.tools.landing_sim import LandingCase, land_offline


def test_that_the_rigid_body_lands_on_the_moving_pad_in_wind_with_a_noisy_late_feed():
    pad = compile_mission({"name": "ship", "start_m": [0, 0, 0], "speed_m_s": 1.0, "duration_s": 600,
                           "path": [{"circle": {"center_m": [20.0, 0.0], "turns": 4, "clockwise": True}}]})
    run = land_offline(pad, LandingCase(wind_m_s=2.0, wind_from_deg=250.0, gust_m_s=0.5, pad_noise_m=0.02,
                                        latency_s=0.05, seed=3))
    assert run.landed and run.result == "landed" and run.attempts == 1, run
    assert run.error_m < 0.25 and -0.5 <= run.vertical_speed_m_s < 0.0, run


def test_that_a_calm_landing_touches_down_near_the_centre_and_the_deck_carries_it():
    run = land_offline(load_mission("pad"))
    assert run.landed and run.error_m < 0.1 and math.isfinite(run.vertical_speed_m_s), run


def test_that_simulate_lands_and_a_landing_that_never_meets_its_gate_is_exit_10(capsys):
    assert main(["simulate", "pad", "--end", "land-on-target", "--model", "rigid-body", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["landing"]["landed"] and doc["landing"]["result"] == "landed"
    # a pad feed this noisy never holds the gate (0.3 m/s of relative speed at the pad, 0.75 at the approach)
    assert main(["simulate", "pad", "--end", "land-on-target", "--model", "rigid-body", "--target-noise", "0.5",
                 "--json"]) == 10
    doc = json.loads(capsys.readouterr().out)
    assert not doc["landing"]["landed"] and "no gate at the approach height" in doc["landing"]["failure"]
