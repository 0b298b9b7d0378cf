"""``apf-gcs dataset``: the scenarios, the rows, the Parquet shards and their card, the resume."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow", reason="pyarrow (the learn extra) is not installed: pip install '.[learn]'")
import pyarrow.parquet as pq  # noqa: E402

from apf_gcs.core.metrics import COL, LOG_COLUMNS  # noqa: E402
from apf_gcs.tools.dataset import main  # noqa: E402
from apf_gcs.tools.dataset_schema import KEYS, SCHEMA, columns_of  # noqa: E402
from apf_gcs.tools.scenarios import PAPER_SHAPES, scenario  # noqa: E402


def test_a_seed_is_one_scenario_and_the_scenarios_cover_every_kind():
    assert scenario(7) == scenario(7) and scenario(7) != scenario(8)
    many = [scenario(s) for s in range(200)]
    kinds = {(m, law, o) for m in ("ardrone", "rigid-body") for law in ("paper", "preview")
             for o in ("attitude", "velocity")}
    assert {(s.model, s.law, s.output) for s in many} == kinds
    assert {s.shape for s in many} == {"random", *PAPER_SHAPES}
    assert 0.1 < sum(s.shape != "random" for s in many) / len(many) < 0.3  # the paper's share, 0.2
    assert any(s.wind_m_s > 0 for s in many) and any(s.wind_m_s == 0 for s in many)
    for s in many[:40]:  # every scenario is a mission the compiler takes
        traj = s.trajectory()
        assert traj.duration_s > 5 and all(math.isfinite(x) for x in traj.at(traj.duration_s / 2)[0])
    kinds = {next(iter(seg)) for s in many if s.shape == "random" for seg in s.doc["path"]}
    assert kinds == {"line", "arc", "hold", "climb"}


def test_the_rows_are_what_the_law_saw_commanded_and_then_met():
    n, dt = 60, 0.05
    log = np.zeros((n, len(LOG_COLUMNS)))
    t = np.arange(n) * dt
    log[:, COL["t_s"]] = t
    log[:, COL["target_e_m"]], log[:, COL["drone_e_m"]] = 3.0 + t, 1.0  # 2 m east of the vehicle, and going
    log[:, COL["target_n_m"]], log[:, COL["drone_n_m"]] = -1.0, 0.5     # 1.5 m south of it
    log[:, COL["target_ve_m_s"]] = 0.5 * t  # accelerating east at 0.5 m/s^2
    log[:, COL["error_m"]] = np.arange(n)
    tilt = np.column_stack([np.full(n, 0.1), np.full(n, -0.2)])
    cols = columns_of(log, tilt, dt)
    assert cols["rel_e_m"][0] == pytest.approx(2.0) and cols["rel_n_m"][0] == pytest.approx(-1.5)
    # no law's reference given: the target, its acceleration estimated
    assert cols["ref_e_m"][0] == pytest.approx(2.0) and cols["ref_ae_m_s2"][-1] == pytest.approx(0.5, abs=0.05)
    assert cols["target_ae_m_s2"][-1] == pytest.approx(0.5, abs=0.05)  # the estimator has settled on it
    assert cols["vehicle_roll_left_rad"][3] == 0.1 and cols["vehicle_pitch_forward_rad"][3] == -0.2
    assert cols["error_1s_m"][0] == 20 and cols["error_1s_m"][n - 21] == n - 1  # 20 periods of 50 ms on
    assert np.isnan(cols["error_1s_m"][n - 20:]).all()


def test_a_dataset_is_parquet_with_its_cards_schema_kept_on_a_resume_and_made_again_from_its_seeds(tmp_path, capsys):
    out = tmp_path / "ds"
    assert main([str(out), "--scenarios", "3", "--shard-size", "2", "--workers", "1", "--seed", "40"]) == 0
    card = json.loads((out / "dataset.json").read_text())
    table = pq.read_table(out / "data")
    assert table.schema.names == [c["name"] for c in card["schema"]] == [c.name for c in SCHEMA]
    assert table.num_rows == card["rows"] > 0 and len(card["shards"]) == 2
    assert card["seeds"] == [40, 42] and sorted(set(table.column("scenario").to_pylist())) == [40, 41, 42]
    assert card["command"] == ["apf-gcs", "dataset", str(out), "--scenarios", "3", "--shard-size", "2", "--workers",
                               "1", "--seed", "40"]
    units = {c["name"]: c["unit"] for c in card["schema"]}
    assert units["rel_e_m"] == "m" and units["target_ae_m_s2"] == "m/s^2" and "ENU" in card["frames"]["world"]
    assert "| `vc_e_m_s` | output | m/s |" in (out / "README.md").read_text()
    first = pq.read_table(out / "data" / "shard-00000.parquet")
    assert main([str(out), "--scenarios", "3", "--shard-size", "2", "--workers", "1", "--seed", "40"]) == 0
    assert "2 shards (2 kept from before)" in capsys.readouterr().out
    (out / "data" / "shard-00000.parquet").unlink()
    assert main([str(out), "--scenarios", "3", "--shard-size", "2", "--workers", "1", "--seed", "40"]) == 0
    assert "(1 kept from before)" in capsys.readouterr().out
    again = pq.read_table(out / "data" / "shard-00000.parquet")  # the same rows from the same seeds
    assert again.schema.equals(first.schema) and all(
        np.array_equal(np.asarray(again.column(n).to_pylist(), dtype=object if n in KEYS else float),
                       np.asarray(first.column(n).to_pylist(), dtype=object if n in KEYS else float),
                       equal_nan=n not in KEYS) for n in first.schema.names)
    # a torn shard (a killed run) is made again, not kept
    (out / "data" / "shard-00001.parquet").write_bytes(b"PAR1 torn")
    assert main([str(out), "--scenarios", "3", "--shard-size", "2", "--workers", "1", "--seed", "40"]) == 0
    assert "(1 kept from before)" in capsys.readouterr().out


def test_a_dask_local_cluster_writes_the_shards_that_local_processes_do(tmp_path, capsys):
    pytest.importorskip("distributed", reason="the dask extra (pip install 'apf-gcs[dask]')")
    args = ["--scenarios", "2", "--shard-size", "1", "--workers", "2", "--seed", "7"]
    assert main([str(tmp_path / "local"), *args]) == 0
    assert main([str(tmp_path / "dask"), *args, "--dask", "local"]) == 0
    for shard in ("shard-00000.parquet", "shard-00001.parquet"):
        a, b = (pq.read_table(tmp_path / d / "data" / shard) for d in ("local", "dask"))
        assert a.num_rows == b.num_rows > 0 and a.schema.equals(b.schema), shard
        assert all(np.array_equal(np.asarray(a.column(n).to_pylist(), dtype=object if n in KEYS else float),
                                  np.asarray(b.column(n).to_pylist(), dtype=object if n in KEYS else float),
                                  equal_nan=n not in KEYS) for n in a.schema.names), shard


@pytest.mark.parametrize(("args", "said"), [
    (["--from-logs", "/nonexistent"], "--from-logs /nonexistent: not a folder"),
    (["--scenarios", "0"], "--scenarios: must be in 1..10000000, got 0"),
    (["--paper-share", "nan"], "--paper-share"),
])
def test_bad_dataset_flags_are_one_line_errors(tmp_path, args, said):
    r = subprocess.run([sys.executable, "-m", "apf_gcs", "dataset", str(tmp_path / "ds"), *args],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and said in r.stderr and len(r.stderr.strip().splitlines()) <= 2, r.stderr
    assert "Traceback" not in r.stderr


def test_garbage_logs_a_garbage_policy_and_a_folder_that_is_no_data_set_are_one_line_errors(tmp_path):
    folder = tmp_path / "logs" / "flight"
    folder.mkdir(parents=True)
    (folder / "summary.json").write_text('{"mission": "x"}')
    (folder / "flight.tlog").write_bytes(bytes(range(256)) * 2)
    (folder / "x.csv").write_text("a,b\n1,2\n")
    (tmp_path / "bad.npz").write_text("nope")
    cases = [(["dataset", str(tmp_path / "ds"), "--from-logs", str(tmp_path / "logs")], "not a flight's CSV"),
             (["simulate", "circle", "--law", f"learned:{tmp_path / 'bad.npz'}"], "not a policy file of apf-gcs train"),
             (["train", str(tmp_path / "logs"), str(tmp_path / "pol")], "no data/ folder")]
    for args, said in cases:
        r = subprocess.run([sys.executable, "-m", "apf_gcs", *args], capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and said in r.stderr and "Traceback" not in r.stderr, (args, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr
