"""The learned controller (core.learned) and its net, and ``apf-gcs train`` end to end on a small data set."""

import json
import math

import numpy as np
import pytest

from apf_gcs.core.law import LawParams, VehicleScales
from apf_gcs.core.learned import FEATURES, NetParams, Policy, SafetyNet
from apf_gcs.core.preview import PreviewParams, TrackingLaw


def linear_policy(teacher="paper", gain=0.5, lo=-5.0, hi=5.0) -> Policy:
    """V_C = V_T + gain * (target - vehicle): one linear layer on unscaled inputs, its range [lo, hi] each."""
    n = len(FEATURES)
    w = np.zeros((n, 3))
    for i in range(3):
        w[i, i] = gain  # rel
        w[3 + i, i] = 1.0  # the target's velocity
    return Policy(teacher, "tanh", (w,), (np.zeros(3),), np.zeros(n), np.ones(n), np.full(n, lo), np.full(n, hi), 4.0)


def test_a_saved_policy_loads_and_computes_the_same_and_a_file_that_is_none_is_one_line(tmp_path):
    rng = np.random.default_rng(3)
    n = len(FEATURES)
    p = Policy("preview", "tanh", (rng.normal(size=(n, 8)), rng.normal(size=(8, 3))), (rng.normal(size=8),
               rng.normal(size=3)), rng.normal(size=n), rng.uniform(0.5, 2, n), -np.ones(n), np.ones(n), 3.0)
    p.save(tmp_path / "p.npz")
    q = Policy.load(tmp_path / "p.npz")
    x = rng.normal(size=(5, n))
    assert np.allclose(p(x), q(x)) and q.teacher == "preview" and q.weight_count == n * 8 + 8 + 8 * 3 + 3
    (tmp_path / "bad.npz").write_text("not numpy")
    with pytest.raises(ValueError, match="not a policy file of apf-gcs train"):
        Policy.load(tmp_path / "bad.npz")
    np.savez(tmp_path / "other.npz", w0=np.zeros((2, 3)))
    with pytest.raises(ValueError, match="not a policy file of apf-gcs train"):
        Policy.load(tmp_path / "other.npz")


def test_the_net_flies_the_policy_inside_its_data_and_the_teacher_outside_it_held_then_given_back():
    net = SafetyNet(linear_policy(lo=-2.0, hi=2.0), NetParams(hold_s=1.0, max_error_m=1.5))
    inside = np.zeros(len(FEATURES))
    inside[0] = 0.4
    assert net.choose(0.0, inside, 0.4, False) == pytest.approx((0.2, 0.0, 0.0))
    outside = inside.copy()
    outside[0] = 3.0  # 2 m beyond the data's range of 4 m, widened by a tenth of it: outside
    assert net.choose(0.05, outside, 0.4, False) is None
    assert net.choose(0.5, inside, 0.4, False) is None  # held for hold_s
    assert net.choose(1.1, inside, 0.4, False) is not None  # then given back
    assert net.choose(1.2, inside, 2.0, False) is None  # an error growing past 1.5 m (0.4 m a second before)
    assert net.choose(2.3, inside * np.nan, 0.4, False) is None  # not finite
    assert net.choose(3.4, inside, 0.4, True) is None  # an obstacle near
    s = net.summary()
    assert s["takeovers"] == {"input outside the training data (ref_e_m)": 1, "tracking error growing past 1.5 m": 1,
                              "input outside the training data (not finite)": 1, "an obstacle shapes the command": 1}
    assert s["periods"] == 7 and s["policy_periods"] == 2 and s["teacher_periods"] == 5


def test_an_error_past_the_bound_is_the_teachers_while_it_grows_and_the_policys_while_it_closes():
    net = SafetyNet(linear_policy(lo=-2.0, hi=2.0), NetParams(hold_s=0.5, max_error_m=1.5, growth_window_s=1.0))
    x = np.zeros(len(FEATURES))
    assert net.choose(0.0, x, 3.0, False) is None  # nothing seen before: the teacher
    assert net.choose(0.4, x, 3.2, False) is None  # growing (and held)
    assert net.choose(1.6, x, 2.9, False) is not None  # past the bound, but below what it was 1 s before: closing
    assert net.choose(2.0, x, 2.6, False) is not None
    assert net.choose(3.0, x, 2.7, False) is None  # above what it was a second before (2.6): growing again
    assert net.summary()["takeovers"] == {"tracking error growing past 1.5 m": 2}


def test_the_learned_law_sends_the_policys_v_c_through_the_papers_equations_and_keeps_the_fence():
    from apf_gcs.core.fence import Fence

    teacher = TrackingLaw("paper", LawParams(), PreviewParams(), VehicleScales())
    learned = TrackingLaw("paper", LawParams(), PreviewParams(), VehicleScales(),
                          net=SafetyNet(linear_policy(gain=0.5)))
    drone, target, tv = (0.0, 0.0, 1.0), (1.0, 0.5, 1.0), (0.3, 0.0, 0.0)
    out, _ = learned(0.0, drone, (0.0, 0.0, 0.0), 0.0, target, tv)
    assert out.v_cmd_enu_m_s == pytest.approx((0.3 + 0.5, 0.25, 0.0))
    ref, _ = teacher(0.0, drone, (0.0, 0.0, 0.0), 0.0, target, tv)
    assert out.v_cmd_enu_m_s != pytest.approx(ref.v_cmd_enu_m_s)  # not the teacher's
    assert out.commands.pitch > 0 and out.commands.roll > 0  # forward (east, the heading) and left (north)
    fenced = TrackingLaw("paper", LawParams(), PreviewParams(), VehicleScales(), Fence(radius_m=1.0),
                         net=SafetyNet(linear_policy(gain=2.0)))
    out, _ = fenced(0.0, (0.99, 0.0, 1.0), (0.0, 0.0, 0.0), 0.0, (3.0, 0.0, 1.0), (1.0, 0.0, 0.0))
    assert out.v_cmd_enu_m_s[0] <= 0.05  # at the fence's edge, nothing more outward


def test_train_clones_then_daggers_and_the_policy_flies_simulate_behind_its_net(tmp_path, capsys):
    pytest.importorskip("sklearn", reason="scikit-learn (the learn extra) is not installed: pip install '.[learn]'")
    from apf_gcs.tools.cli import main as cli
    from apf_gcs.tools.dataset import main as dataset
    from apf_gcs.tools.train import main as train

    assert dataset([str(tmp_path / "ds"), "--scenarios", "24", "--shard-size", "6", "--workers", "1", "--quiet",
                    "--paper-share", "0.5"]) == 0
    assert train([str(tmp_path / "ds"), str(tmp_path / "pol"), "--teacher", "paper", "--rounds", "1",
                  "--dagger-scenarios", "2", "--heldout-flights", "1", "--epochs", "15", "--hidden", "16"]) == 0
    record = json.loads((tmp_path / "pol" / "train.json").read_text())
    assert [r["kind"] for r in record["rounds"]] == ["behaviour cloning", "DAgger"]
    assert record["rounds"][1]["train_rows"] > record["rounds"][0]["train_rows"]  # DAgger's rows added
    assert all(math.isfinite(r["heldout_vc_rms_m_s"]) for r in record["rounds"])
    assert (tmp_path / "pol" / "train.png").stat().st_size > 10_000
    assert Policy.load(tmp_path / "pol" / "policy.npz").weight_count == record["weights"] < 5000
    out = tmp_path / "sim"
    capsys.readouterr()
    assert cli(["simulate", "circle", "--law", f"learned:{tmp_path / 'pol' / 'policy.npz'}", "--out", str(out),
                "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    net = summary["learned"]
    assert net["teacher"] == "paper" and net["periods"] == 4001
    assert net["policy_periods"] + net["teacher_periods"] == net["periods"] and net["policy_periods"] > 0
    assert math.isfinite(summary["rms_error_m"])
