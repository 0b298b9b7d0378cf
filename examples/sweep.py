"""A sweep with the public API: the tracking error of the paper's law against
k_psi (eq. 20) on the four missions, offline and vectorised, then one live
flight of the best value against the bundled simulator.

    python examples/sweep.py [--out sweep.png] [--no-flight]

Everything it uses is ``apf_gcs``'s public API: ``load_mission``,
``LawParams``, ``simulate_batch`` and the awaitable ``fly``.
"""

from __future__ import annotations

import argparse
import asyncio
from dataclasses import replace
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from apf_gcs import LawParams, fly, load_mission, simulate_batch  # noqa: E402

MISSIONS = Path(__file__).resolve().parent.parent / "missions"
K_YAW = np.linspace(0.25, 3.0, 12)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("sweep.png"))
    ap.add_argument("--no-flight", action="store_true", help="offline only")
    a = ap.parse_args()
    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    best = {}
    for name in tqdm(("rectangle", "triangle", "circle", "figure_eight"), desc="sweep", unit="mission"):
        traj = load_mission(MISSIONS / f"{name}.yaml")
        batch = simulate_batch(traj, [replace(LawParams(), k_yaw=float(k)) for k in K_YAW])
        rms = [batch.metrics(i).rms_error_m for i in range(len(K_YAW))]
        ax.plot(K_YAW, rms, marker="o", label=name)
        best[name] = float(K_YAW[int(np.argmin(rms))])
        tqdm.write(f"{name:13} best k_psi {best[name]:.2f}: RMS {min(rms):.3f} m (paper's 1.0: "
              f"{np.interp(1.0, K_YAW, rms):.3f} m)")
    ax.axvline(1.0, color="0.5", linestyle=":", label="the paper's k_psi = 1")
    ax.set(xlabel="k_psi (eq. 20)", ylabel="RMS tracking error [m]",
           title="Offline sweep, AR Drone model, attitude output")
    ax.legend(loc="upper right", fontsize="small")
    fig.savefig(a.out, dpi=120)
    print(f"figure: {a.out}")
    if not a.no_flight:
        summary = asyncio.run(fly(MISSIONS / "rectangle.yaml", speedup=20, k_yaw=best["rectangle"],
                                  output="attitude", log_dir=Path("runs") / "sweep-flight"))
        print(f"live rectangle, k_psi {best['rectangle']:.2f}: {summary['end_reason']}, RMS "
              f"{summary.get('rms_error_m', float('nan')):.3f} m (exit {summary['exit_code']})")


if __name__ == "__main__":
    main()
