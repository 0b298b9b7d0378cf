"""Figures: the formats, and runs that coincide said to coincide."""

import numpy as np
import pytest

from apf_gcs.tools.figures import _labels, plot_runs


def runs():
    t = np.linspace(0.0, 10.0, 50)
    target = np.column_stack([np.cos(t), np.sin(t), 0.1 * t])
    a = target + 0.2
    return t, target, [a, a.copy(), target + 0.5], ["R = inf", "V_max = 0", "paper"]


@pytest.mark.parametrize("fmt, magic", [("png", b"\x89PNG"), ("svg", b"<?xml"), ("pdf", b"%PDF")])
def test_that_a_figure_is_written_in_the_asked_format(tmp_path, fmt, magic):
    t, target, drones, labels = runs()
    path = plot_runs(tmp_path / f"f.{fmt}", "title", t, target, drones, [np.ones_like(t)] * 3, labels, 2.0)
    assert path.read_bytes().startswith(magic)


def test_that_an_unknown_format_is_refused():
    t, target, drones, labels = runs()
    with pytest.raises(ValueError, match="png, svg, pdf"):
        plot_runs("f.jpg", "title", t, target, drones, [np.ones_like(t)] * 3, labels)


def test_that_a_run_repeating_an_earlier_one_says_so():
    _, _, drones, labels = runs()
    assert _labels(drones, labels) == ["R = inf", "V_max = 0 (same as R = inf)", "paper"]
