"""A learned policy against its teacher and the paper's law, offline and on the SITLs (docs/learning.md).

    python benchmarks/studies/learned.py POLICY.npz [--random 100] [--first-seed 1000000]
        [--sitl [ardupilot] [px4]] [--no-offline] [--compare OTHER.npz]

* **The paper's four shapes** (whole missions) and ``--random`` random held-out paths (scenario seeds from
  ``--first-seed``, never in a data set of the default seeds), each flown offline in its scenario's model and
  output by the policy behind its net, by its teacher, and by the paper's law: RMS of each, the policy's ratio to
  the teacher, and the share of periods the net took;
* ``--compare``: a second policy (behaviour cloning alone, say) on the same flights, side by side;
* ``--sitl``: the circle and the figure eight on ArduCopter SITL (speed-up 10) or PX4 SIH (speed-up 5, 2.5 m
  up) from a cold boot, the policy and the teacher, each measured by apf-gcs's own RMS (``--no-offline``: these
  alone).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from dataclasses import replace
from pathlib import Path

from apf_gcs.core.learned import Policy
from apf_gcs.core.mission import load_mission, packaged_missions
from apf_gcs.tools.offline import Disturbances, simulate
from apf_gcs.tools.scenarios import PAPER_SHAPES, scenario


def fly(traj, model: str, output: str, law: str, policy: Policy | None, d: Disturbances):
    r = simulate(traj, output=output, model=model, law=law, policy=policy, disturbances=d)
    return r.metrics.rms_error_m, (r.net or {}).get("teacher_share", 0.0)


def offline(policies: dict[str, Policy], shapes: list, rows: list) -> None:
    teacher = next(iter(policies.values())).teacher
    for name, traj, model, output, d in shapes:
        t, _ = fly(traj, model, output, teacher, None, d)
        p, _ = fly(traj, model, output, "paper", None, d)
        row = {"case": name, "teacher": t, "paper": p}
        for k, pol in policies.items():
            row[k], row[f"{k} net"] = fly(traj, model, output, teacher, pol, d)
        rows.append(row)


SITL_SPEEDUP = {"ardupilot": 10, "px4": 5}


def sitl(policy_path: Path, teacher: str, kind: str) -> None:
    from apf_gcs.testing.procs import MISSION_DIR, SITL_ALT_OFFSET_M, finish, gcs
    from apf_gcs.testing.sitl import flown

    speedup = SITL_SPEEDUP[kind]
    for mission in ("circle", "figure_eight"):
        for law in (teacher, f"learned:{policy_path}"):
            with tempfile.TemporaryDirectory() as tmp:
                rc, s, err = flown(kind, speedup, 3, lambda sitl, law=law, mission=mission, tmp=tmp: finish(gcs(
                    "--connect", sitl.connect, *sitl.failsafe_flags, "--sysid", str(sitl.sysid), "--mission",
                    str(MISSION_DIR / f"{mission}.yaml"),
                    "--speedup", str(sitl.speedup), "--alt-offset", str(SITL_ALT_OFFSET_M[kind]), "--law", law,
                    "--duration", "120", "--no-record", log_dir=Path(tmp)), timeout_s=300))
            net = s.get("learned") or {}
            print(f"| {kind} | {mission} | {'policy' if law.startswith('learned') else teacher} | {rc} | "
                  f"{s.get('rms_error_m')} | {net.get('teacher_share', '')} |", flush=True)


def offline_report(policies: dict[str, Policy], teacher: str, first_seed: int, count: int) -> None:
    """The paper's shapes, then ``count`` random held-out paths: each policy against its teacher and the paper's."""
    calm = Disturbances()
    shapes = [(s, load_mission(packaged_missions()[s]), "ardrone", "attitude", calm) for s in PAPER_SHAPES]
    shapes += [(f"{s} (rigid body, velocity)", load_mission(packaged_missions()[s]), "rigid-body", "velocity", calm)
               for s in PAPER_SHAPES]
    held = []
    for seed in range(first_seed, first_seed + count):
        sc = replace(scenario(seed, paper_share=0.0), law=teacher)
        held.append((f"random {seed}", sc.trajectory(), sc.model, sc.output,
                     Disturbances(wind_m_s=sc.wind_m_s, wind_from_deg=sc.wind_from_deg, gust_m_s=sc.gust_m_s,
                                  seed=sc.seed)))
    rows: list[dict] = []
    offline(policies, shapes, rows)
    keys = list(policies)
    print("| case | teacher RMS (m) | paper's law RMS (m) | " + " | ".join(f"{k} RMS (m) | {k} / teacher | "
                                                                       f"{k}: net's share" for k in keys) + " |")
    print("|---|---:|---:|" + "---:|---:|---:|" * len(keys))
    for r in rows:
        print(f"| {r['case']} | {r['teacher']:.3f} | {r['paper']:.3f} | " + " | ".join(
            f"{r[k]:.3f} | {r[k] / r['teacher']:.2f} | {100 * r[k + ' net']:.1f} %" for k in keys) + " |")
    random_rows: list[dict] = []
    offline(policies, held, random_rows)
    teacher_worse = sum(1 for r in random_rows if r["teacher"] > r["paper"])
    print(f"{len(random_rows)} random held-out paths: the teacher worse than the paper's law in {teacher_worse}")
    for k in keys:
        ratios = [r[k] / r["teacher"] for r in random_rows if r["teacher"] > 0]
        worse = sum(1 for r in random_rows if r[k] > r["paper"])
        both = sum(1 for r in random_rows if r[k] > r["paper"] and r["teacher"] > r["paper"])
        nets = [r[k + " net"] for r in random_rows]
        print(f"{len(random_rows)} random held-out paths, {k}: ratio to the teacher median "
              f"{statistics.median(ratios):.2f}, p90 {sorted(ratios)[int(0.9 * len(ratios))]:.2f}, max "
              f"{max(ratios):.2f}; worse than the paper's law in {worse} ({both} where the teacher is too); the net's "
              f"share median {100 * statistics.median(nets):.2f} %, mean {100 * statistics.mean(nets):.2f} %")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("policy", type=Path)
    ap.add_argument("--compare", type=Path)
    ap.add_argument("--random", type=int, default=100)
    ap.add_argument("--first-seed", type=int, default=1_000_000)
    ap.add_argument("--sitl", nargs="*", choices=("ardupilot", "px4"), default=None,
                    help="fly on these SITLs too (none named: ArduCopter)")
    ap.add_argument("--no-offline", action="store_true", help="the SITL flights alone")
    a = ap.parse_args()
    policies = {"policy": Policy.load(a.policy)}
    if a.compare:
        policies["compared"] = Policy.load(a.compare)
    teacher = policies["policy"].teacher
    if not a.no_offline:
        offline_report(policies, teacher, a.first_seed, a.random)
    if a.sitl is not None:
        print("| autopilot | mission | law | exit | RMS (m) | net's share |\n|---|---|---|---:|---:|---:|")
        for kind in a.sitl or ["ardupilot"]:
            sitl(a.policy, teacher, kind)


if __name__ == "__main__":
    main()
