"""apf-gcs tune: the search, the refinement, the params file it writes, local
processes and a Dask LocalCluster giving the same answer."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from apf_gcs.core import options
from apf_gcs.core.mission import compile_mission
from apf_gcs.tools import tune
from apf_gcs.tools.config import SimulateOptions

# a short mission with two corners and an altitude step: a run takes a fraction of a second
SHORT = {"name": "short", "start_m": [0.5, 0.5, 0.5], "drone_start_m": [0, 0, 0], "start_delay_s": 5,
         "speed_m_s": 0.7, "duration_s": 30, "altitude_steps": [{"at_s": 15, "dz_m": 0.5}],
         "path": [{"polyline": {"points_m": [[4.5, 0.5], [4.5, 3.5], [0.5, 3.5]]}}]}


@pytest.fixture()
def mission_file(tmp_path):
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(SHORT))
    return path


def _problem(law="preview", metric="rms_error_m", *argv):
    opts = options.resolve(SimulateOptions, options.parser(SimulateOptions, "t", "").parse_args(
        ["mission", "--law", law, *argv]), "simulate")
    return tune.problem_of(compile_mission(SHORT), opts, metric)


def test_the_search_starts_from_the_current_values_and_keeps_inside_the_bounds():
    dims = tune.SPACES["paper"]
    start = (3.78, 1.0, 1.0, 1.0)
    pts = tune.candidates(dims, start, "random", 50, np.random.default_rng(1))
    assert pts[0] == start and len(pts) == 51
    arr = np.array(pts[1:])
    assert (arr >= [d.lo for d in dims]).all() and (arr <= [d.hi for d in dims]).all()
    grid = tune.candidates(dims, start, "grid", 16, np.random.default_rng(1))
    assert len(grid) == 1 + 2 ** 4  # 16 ** (1/4) = 2 levels per parameter
    assert {g[0] for g in grid[1:]} == {dims[0].lo, dims[0].hi}


def test_tuning_never_ends_worse_than_it_started_and_the_refinement_improves_on_the_search():
    problem = _problem()
    pool = tune.LocalPool(1)
    ev, _ = tune.tune(problem, "random", 4, 0, [0], pool, rng_seed=2)
    ev_refined, _ = tune.tune(problem, "random", 4, 12, [0], pool, rng_seed=2)
    assert ev.best()[1] <= ev.scores[0]
    assert ev_refined.best()[1] <= ev.best()[1]
    assert ev_refined.runs == len(ev_refined.points) <= 5 + 12
    # each score is that point's own offline run
    x, score = ev_refined.best()
    assert tune.run_one(problem, x, 0) == score


def test_monte_carlo_seeds_are_averaged():
    problem = _problem("preview", "rms_error_m", "--target-noise", "0.05")
    x = tune.start_point(problem)
    one = [tune.run_one(problem, x, s) for s in (0, 1, 2)]
    assert len(set(one)) == 3  # the seeds differ
    got = tune.score_points(problem, [x], [0, 1, 2], tune.LocalPool(1), lambda: None)
    assert got == [pytest.approx(float(np.mean(one)))]


def test_the_command_writes_a_params_file_that_simulate_takes_unchanged(tmp_path, mission_file):
    out = tmp_path / "tuned"
    r = subprocess.run([sys.executable, "-m", "apf_gcs", "tune", str(mission_file), "--law", "preview",
                        "--metric", "peak", "--samples", "4", "--refine", "4", "--workers", "2", "--out", str(out),
                        "--json"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    record = json.loads(r.stdout.strip().splitlines()[-1])
    assert record["best_score_m"] <= record["start_score_m"] and record["workers"] == 2
    params = yaml.safe_load((out / "params.yaml").read_text())
    assert params["law"] == "preview" and set(params) == {"law", "lookahead_s", "k_v_1_s", "v_max_m_s", "k_yaw"}
    sim = subprocess.run([sys.executable, "-m", "apf_gcs", "simulate", str(mission_file), "--params",
                          str(out / "params.yaml"), "--out", str(tmp_path / "sim"), "--json"],
                         capture_output=True, text=True, timeout=120)
    assert sim.returncode == 0, sim.stderr
    # the file's values are rounded to 4 digits: the same run, to within that
    assert json.loads(sim.stdout.strip().splitlines()[-1])["max_horizontal_error_m"] == pytest.approx(
        record["best_score_m"], rel=0.05)


@pytest.mark.parametrize(("flags", "message"), [
    (["--samples", "0"], "--samples: must be in 1..100000"),
    (["--seeds", "two"], "--seeds: not a whole number"),
    (["--telemetry-loss", "1.5"], "--telemetry-loss: must be in 0..0.9"),
    (["--metric", "mean"], "--metric: invalid choice"),
    (["--dask", "tcp://127.0.0.1:9", "--dask-timeout", "1"], "--dask tcp://127.0.0.1:9: cannot reach the scheduler"),
    (["--dask-timeout", "0"], "--dask-timeout: must be in 0.1..600 s"),
])
def test_bad_tuning_flags_are_one_line_errors(mission_file, flags, message):
    r = subprocess.run([sys.executable, "-m", "apf_gcs", "tune", str(mission_file), *flags],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert message in r.stderr and len(r.stderr.strip().splitlines()) <= 2, r.stderr


def test_a_dask_cluster_gives_the_same_answer_as_local_processes(tmp_path, mission_file):
    distributed = pytest.importorskip("distributed", reason="the dask extra (pip install 'apf-gcs[dask]')")
    problem = _problem(law="paper", metric="p95_error_m")
    local = tune.LocalPool(2)
    try:
        ev_local, _ = tune.tune(problem, "random", 5, 3, [0, 1], local, rng_seed=4)
    finally:
        local.close()
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        pool = tune.DaskPool(c.scheduler_address)
        try:
            assert pool.workers == 2
            ev_dask, _ = tune.tune(problem, "random", 5, 3, [0, 1], pool, rng_seed=4)
        finally:
            pool.close()
    assert ev_dask.points == ev_local.points
    assert ev_dask.scores == ev_local.scores
