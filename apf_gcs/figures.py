"""Figures in the paper's style: trajectories in 3-D and in plan, and the
tracking error against time. Written with matplotlib's Agg backend (no screen)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _axes():
    fig = plt.figure(figsize=(13, 4.6), layout="constrained")
    ax3 = fig.add_subplot(1, 3, 1, projection="3d")
    ax3.set_box_aspect(None, zoom=0.82)
    axp = fig.add_subplot(1, 3, 2)
    axe = fig.add_subplot(1, 3, 3)
    ax3.set(xlabel="x east [m]", ylabel="y north [m]", zlabel="z up [m]")
    axp.set(xlabel="x east [m]", ylabel="y north [m]", aspect="equal", title="plan")
    axe.set(xlabel="t [s]", ylabel="tracking error [m]", title="tracking error")
    axp.grid(True, alpha=0.3)
    axe.grid(True, alpha=0.3)
    return fig, ax3, axp, axe


def plot_runs(
    path: str | Path,
    title: str,
    t_s: np.ndarray,
    target_enu_m: np.ndarray,
    drones_enu_m: list[np.ndarray],
    errors_m: list[np.ndarray],
    labels: list[str],
    tracking_from_s: float | None = None,
) -> Path:
    """One figure: the reference (target) and any number of drone runs."""
    fig, ax3, axp, axe = _axes()
    fig.suptitle(title)
    ax3.plot(*target_enu_m.T, "k--", lw=1.2, label="Ref.")
    axp.plot(target_enu_m[:, 0], target_enu_m[:, 1], "k--", lw=1.2, label="Ref.")
    for drone, err, label in zip(drones_enu_m, errors_m, labels, strict=True):
        (line,) = ax3.plot(*drone.T, lw=1.0, label=label)
        axp.plot(drone[:, 0], drone[:, 1], lw=1.0, color=line.get_color(), label=label)
        axe.plot(t_s, err, lw=0.9, color=line.get_color(), label=label)
    if tracking_from_s is not None:
        axe.axvline(tracking_from_s, color="grey", lw=0.8, ls=":")
    axp.legend(fontsize=8, loc="best")
    if len(labels) > 1:
        axe.legend(fontsize=8, loc="upper right")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
