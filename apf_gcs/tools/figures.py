"""Figures in the paper's style: trajectories in 3-D and in plan, the height
and the tracking error against time. Written with matplotlib's Agg backend
(no screen), as PNG, SVG or PDF.

Made to be read as a paper's figures are:

* one legend for the whole figure, below the panels, never over the data;
* runs told apart by colour *and* line style, and a run that is the same
  as an earlier one to plotting precision says so in its label (the
  paper's R = inf and V_max = 0 runs of its Fig. 24 coincide exactly: with
  either, the law adds nothing to the target's velocity);
* the reference drawn last, dashed, so a drone on it does not hide it;
* a labelled line where tracking starts.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

FORMATS = ("png", "svg", "pdf")
STYLES = ("-", "--", "-.", ":")
SAME_WITHIN_M = 1e-3  # two runs closer than this everywhere draw as one line


def _axes():
    fig = plt.figure(figsize=(13, 8.4), layout="constrained")
    ax3 = fig.add_subplot(2, 2, 1, projection="3d")
    ax3.set_box_aspect(None, zoom=0.85)
    axp = fig.add_subplot(2, 2, 2)
    axz = fig.add_subplot(2, 2, 3)
    axe = fig.add_subplot(2, 2, 4, sharex=axz)
    ax3.set(xlabel="x east [m]", ylabel="y north [m]", zlabel="z up [m]")
    ax3.set_title("3-D", fontsize=10)
    axp.set(xlabel="x east [m]", ylabel="y north [m]", aspect="equal")
    axp.set_title("plan", fontsize=10)
    axz.set(xlabel="t [s]", ylabel="z up [m]")
    axz.set_title("height", fontsize=10)
    axe.set(xlabel="t [s]", ylabel="tracking error [m]")
    axe.set_title("tracking error |p_R - p_T|", fontsize=10)
    for ax in (axp, axz, axe):
        ax.grid(True, alpha=0.3)
    return fig, ax3, axp, axz, axe


def _labels(drones: list[np.ndarray], labels: list[str]) -> list[str]:
    """Each label, with "(same as ...)" where the run repeats an earlier one."""
    out = []
    for i, (drone, label) in enumerate(zip(drones, labels, strict=True)):
        twin = next((labels[j] for j in range(i) if drones[j].shape == drone.shape
                     and np.max(np.abs(drones[j] - drone), initial=0.0) < SAME_WITHIN_M), None)
        out.append(f"{label} (same as {twin})" if twin is not None else label)
    return out


def plot_runs(
    path: str | Path,
    title: str,
    t_s: np.ndarray,
    target_enu_m: np.ndarray,
    drones_enu_m: list[np.ndarray],
    errors_m: list[np.ndarray],
    labels: list[str],
    tracking_from_s: float | None = None,
    obstacles: tuple = (),
) -> Path:
    """One figure: the reference (target) and any number of drone runs; the format
    is the path's suffix (.png, .svg or .pdf). ``obstacles`` (core.obstacles) are drawn in the plan:
    their section at the first run's median height, filled, and their margin's edge, dashed."""
    path = Path(path)
    if path.suffix.lstrip(".") not in FORMATS:
        raise ValueError(f"{path}: a figure is one of {', '.join(FORMATS)}")
    fig, ax3, axp, axz, axe = _axes()
    fig.suptitle(title)
    shown = _labels(drones_enu_m, labels)
    for k, (drone, err, label) in enumerate(zip(drones_enu_m, errors_m, shown, strict=True)):
        style = dict(ls=STYLES[k % len(STYLES)], lw=1.4 if k == 0 else 1.1, color=f"C{k % 10}", label=label)
        ax3.plot(*drone.T, **style)
        axp.plot(drone[:, 0], drone[:, 1], **style)
        axz.plot(t_s, drone[:, 2], **style)
        axe.plot(t_s, err, **style)
    if obstacles:
        _draw_obstacles(axp, obstacles, np.vstack([target_enu_m, *drones_enu_m]),
                        float(np.median(drones_enu_m[0][:, 2])) if len(drones_enu_m[0]) else 0.0)
    ref = dict(color="k", ls=(0, (5, 3)), lw=1.0, alpha=0.85, zorder=5, label="target (reference)")
    ax3.plot(*target_enu_m.T, **ref)
    axp.plot(target_enu_m[:, 0], target_enu_m[:, 1], **ref)
    axz.plot(t_s, target_enu_m[:, 2], **ref)
    if tracking_from_s is not None and tracking_from_s > 0:
        for ax in (axz, axe):
            ax.axvline(tracking_from_s, color="grey", lw=0.8, ls=":", zorder=1)
        axe.annotate("target starts moving", xy=(tracking_from_s, 1.0), xycoords=("data", "axes fraction"),
                     xytext=(3, -3), textcoords="offset points", ha="left", va="top", fontsize=8, color="grey")
    handles, names = axp.get_legend_handles_labels()
    fig.legend(handles, names, loc="outside lower center", ncols=min(len(names), 4), fontsize=9, frameon=False)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _draw_obstacles(ax, obstacles: tuple, points_enu_m: np.ndarray, height_m: float, cells: int = 240) -> None:
    """Each obstacle's section at ``height_m`` (grey) and its margin's edge (dashed), over the data's extent
    and the obstacles' own: the level sets of their distance on a grid, whatever their shape."""
    from matplotlib.lines import Line2D

    lo, hi = points_enu_m[:, :2].min(axis=0), points_enu_m[:, :2].max(axis=0)
    pad = 0.15 * float(max(hi - lo)) + 1.0
    xs, ys = np.linspace(lo[0] - pad, hi[0] + pad, cells), np.linspace(lo[1] - pad, hi[1] + pad, cells)
    for ob in obstacles:
        d = np.array([[ob.clearance((x, y, height_m))[0] for x in xs] for y in ys])
        if d.min() > ob.margin_m:
            continue  # not at this height, or off the plot
        if d.min() < 0:
            ax.contourf(xs, ys, d, levels=[d.min() - 1.0, 0.0], colors=["0.55"], alpha=0.6, zorder=2)
        ax.contour(xs, ys, d, levels=[ob.margin_m], colors=["0.35"], linestyles="dashed", linewidths=0.9, zorder=2)
    ax.add_line(Line2D([], [], color="0.35", ls="--", lw=0.9, label=f"obstacle margins (at {height_m:.1f} m)"))
