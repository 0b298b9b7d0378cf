"""The public Python API: the law, simulate, load_mission and an awaitable fly()."""

import ast
import asyncio
from pathlib import Path

import pytest

import apf_gcs
from apf_gcs.core.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]


def test_that_the_package_exports_the_api():
    for name in ("track", "LawParams", "simulate", "simulate_batch", "load_mission", "fly", "FlightConfig"):
        assert callable(getattr(apf_gcs, name)), name
    assert asyncio.iscoroutinefunction(apf_gcs.fly)
    with pytest.raises(AttributeError):
        apf_gcs.nothing_of_ours  # noqa: B018


@pytest.mark.parametrize("command", [["apf_gcs"], ["apf_gcs", "simulate"], ["apf_sim"]])
def test_that_both_commands_tell_their_version(command):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", *command, "--version"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip().endswith(apf_gcs.__version__), r


def test_that_simulate_and_the_law_work_from_the_package():
    traj = apf_gcs.load_mission(ROOT / "missions" / "circle.yaml")
    m = apf_gcs.simulate(traj, apf_gcs.LawParams(k_yaw=1.5)).metrics
    assert 0.0 < m.rms_error_m < 0.2


def test_that_main_is_the_only_caller_of_asyncio_run():
    callers = []
    for path in list((ROOT / "apf_gcs").rglob("*.py")) + list((ROOT / "sim").rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for fn in ast.walk(tree):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in ast.walk(fn):
                if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "run" \
                        and isinstance(node.func.value, ast.Name) and node.func.value.id == "asyncio":
                    callers.append(f"{path.relative_to(ROOT)}:{fn.name}")
    # apf-gcs's main, and the fault proxy's (a program of its own); the library never
    assert sorted(callers) == ["apf_gcs/tools/cli.py:main", "sim/faultproxy.py:main"]


def test_that_a_bad_option_to_fly_is_a_config_error():
    with pytest.raises(ConfigError, match="warp_factor: not an option"):
        asyncio.run(apf_gcs.fly(ROOT / "missions" / "circle.yaml", warp_factor=9))
    with pytest.raises(ConfigError, match="speedup: must be in 0.01..1000"):
        asyncio.run(apf_gcs.fly(ROOT / "missions" / "circle.yaml", speedup=0))
