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


def test_that_the_obstacles_are_drawn_in_the_plan_at_the_flights_height(tmp_path):
    import matplotlib

    from apf_gcs.core.shapes import Sphere, cylinder

    t, target, drones, labels = runs()
    obstacles = (cylinder((0.0, 0.0), 0.3), Sphere((0.0, 0.0, 9.0), 0.5, name="above the flight"))
    with matplotlib.rc_context({"svg.fonttype": "none"}):  # text as text, to be read back
        svg = plot_runs(tmp_path / "f.svg", "title", t, target, drones, [np.ones_like(t)] * 3, labels, 2.0,
                        obstacles).read_text()
        plain = plot_runs(tmp_path / "g.svg", "title", t, target, drones, [np.ones_like(t)] * 3, labels,
                          2.0).read_text()
    assert "obstacle margins (at 0.7 m)" in svg  # the legend names the section's height (the first run's median)
    assert "obstacle margins" not in plain and len(svg) > len(plain) + 2000
