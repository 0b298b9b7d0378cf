"""``--law learned:MODEL`` against the bundled apf-sim: the policy flies the live path, its teacher behind it, and
the summary says who flew how much and why the net took over."""

import numpy as np
import pytest

from apf_gcs.core.learned import FEATURES, Policy
from apf_gcs.testing.procs import MISSION_DIR, finish, gcs

pytestmark = pytest.mark.integration


def field_policy(lo: float, hi: float) -> Policy:
    """V_C = the reference's velocity + 0.8 (reference - vehicle): the field's linear part, as one layer."""
    n = len(FEATURES)
    w = np.zeros((n, 3))
    for i in range(3):
        w[i, i], w[3 + i, i] = 0.8, 1.0
    return Policy("paper", "tanh", (w,), (np.zeros(3),), np.zeros(n), np.ones(n), np.full(n, lo), np.full(n, hi), 3.0)


def test_a_learned_policy_flies_the_bundled_simulator_and_its_net_takes_over_outside_its_data(tmp_path):
    wide, narrow = tmp_path / "wide.npz", tmp_path / "narrow.npz"
    field_policy(-10.0, 10.0).save(wide)
    field_policy(-0.05, 0.05).save(narrow)  # data that never moved: the circle is outside it
    rc, summary, err = finish(gcs("--mission", str(MISSION_DIR / "circle.yaml"), "--speedup", "max", "--duration",
                                  "50", "--law", f"learned:{wide}", log_dir=tmp_path / "wide"))
    assert rc == 0 and summary["end_reason"] == "mission complete", err
    net = summary["learned"]
    assert net["teacher"] == "paper" and summary["law"] == "paper"
    assert net["policy_periods"] > 0.9 * net["periods"] and net["takeovers"] == {}, net
    assert summary["rms_error_m"] < 0.5, summary["rms_error_m"]
    rc, summary, err = finish(gcs("--mission", str(MISSION_DIR / "circle.yaml"), "--speedup", "max", "--duration",
                                  "50", "--law", f"learned:{narrow}", log_dir=tmp_path / "narrow"))
    assert rc == 0, err
    net = summary["learned"]
    # the teacher flew the circle (the policy only where the vehicle waited still on its target, as in its data)
    assert net["teacher_periods"] > 0.5 * net["periods"] and net["policy_periods"] > 0, net
    assert any(k.startswith("input outside the training data") for k in net["takeovers"]), net
