"""docs/extending.md, as written: its CSV replay, a target source of the page's alone, flown against the
bundled simulator through ``fly(source=...)``."""

import asyncio

import pytest

from apf_gcs import fly
from apf_gcs.core.errors import ConfigError
from apf_gcs.testing.docblocks import python_blocks, run_block

SECTION = "## A new target source: a CSV replay"


def replay_class():
    blocks = python_blocks("extending.md", SECTION)
    assert len(blocks) == 2, "the page's class, then its flight"
    assert "fly(source=CsvReplay(" in blocks[1]
    return run_block(blocks[0])["CsvReplay"]


def write_replay(path, rows):
    path.write_text("t_s,x_m,y_m,z_m\n" + "".join(",".join(f"{v:g}" for v in r) + "\n" for r in rows))
    return path


def test_that_the_pages_csv_replay_flies_the_bundled_simulator(tmp_path):
    CsvReplay = replay_class()
    # a 4 m leg east at 0.4 m/s, a 90 degree turn, 2 m north, then still: at 1 m, about the take-off point
    csv = write_replay(tmp_path / "replay.csv", [(0, 0, 0, 1), (2, 0, 0, 1), (12, 4, 0, 1), (17, 4, 2, 1),
                                                 (40, 4, 2, 1)])
    source = CsvReplay(csv)
    summary = asyncio.run(fly(source=source, duration_s=22, speedup=5, log_dir=tmp_path / "fly"))
    assert summary["exit_code"] == 0 and summary["end_reason"] == "mission complete", summary.get("error")
    assert summary["target_stats"]["accepted"] > 200  # one a period, from the track's start
    assert summary["rms_error_m"] < 0.5, summary["rms_error_m"]
    assert (tmp_path / "fly" / "summary.json").exists()
    # it followed the replay: its last position (the log's) is the replay's end, 4 m east and 2 m north
    rows = (tmp_path / "fly" / "csv-replay.csv").read_text().splitlines()
    head, last = rows[0].split(","), rows[-1].split(",")
    x, y = float(last[head.index("drone_e_m")]), float(last[head.index("drone_n_m")])
    assert abs(x - 4.0) < 0.5 and abs(y - 2.0) < 0.5, (x, y)


@pytest.mark.parametrize("text", ["", "t_s,x_m\n0,1\n", "t_s,x_m,y_m,z_m\n0,0,0,1\n",
                                  "t_s,x_m,y_m,z_m\n0,0,0,1\n0,1,0,1\n", "t_s,x_m,y_m,z_m\n0,0,0,1\n1,nan,0,1\n",
                                  "t_s,x_m,y_m,z_m\n0,0,0,one\n1,0,0,1\n"])
def test_that_the_pages_replay_says_in_one_line_what_is_wrong_with_a_bad_file(tmp_path, text):
    CsvReplay = replay_class()
    with pytest.raises(ConfigError) as err:
        CsvReplay(write_replay(tmp_path / "bad.csv", []) if not text else _file(tmp_path, text))
    assert "\n" not in str(err.value) and "bad.csv" in str(err.value)


def _file(tmp_path, text):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    return path
