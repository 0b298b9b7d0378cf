"""``apf_gcs.fly()``: the flight as an awaitable, in a loop that already runs."""

import asyncio

import apf_gcs
from apf_gcs.testing.procs import MISSION_DIR


def test_that_fly_runs_inside_an_event_loop_that_is_already_running(tmp_path):
    async def notebook_cell():  # a Jupyter cell: the loop runs already, the flight is awaited in it
        return await apf_gcs.fly(MISSION_DIR / "circle.yaml", speedup=20, duration_s=10, log_dir=tmp_path)

    summary = asyncio.run(notebook_cell())
    assert summary["exit_code"] == 0 and summary["end_reason"] == "mission complete"
    assert summary["config"]["duration_s"] == 10 and (tmp_path / "summary.json").exists()
