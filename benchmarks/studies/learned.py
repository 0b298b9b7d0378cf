"""A learned policy against its teacher and the paper's law, offline and on the SITLs (docs/learning.md).

    python benchmarks/studies/learned.py POLICY.npz [--random 100] [--first-seed 1000000]
        [--sitl [ardupilot] [px4]] [--no-offline] [--compare OTHER.npz [--compare-label NAME]] [--json DIR]

* **The paper's four shapes** (whole missions) and ``--random`` random held-out paths (scenario seeds from
  ``--first-seed``, never in a data set of the default seeds), each flown offline in its scenario's model and
  output by the policy behind its net, by its teacher, and by the paper's law: RMS of each, the policy's ratio to
  the teacher, and the share of periods the net took;
* ``--compare``: a second policy (behaviour cloning alone, say) on the same flights, side by side;
* ``--sitl``: the circle and the figure eight on ArduCopter SITL (speed-up 10) or PX4 SIH (speed-up 5, 2.5 m
  up) from a cold boot, the policy and the teacher, each measured by apf-gcs's own RMS (``--no-offline``: these
  alone);
* ``--json DIR``: the figures as ``learned-shapes.json``, ``learned-random.json`` and ``learned-sitl.json``, which
  docs/learning.md's tables are written from (``python -m apf_gcs.testing.tables --write``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
from dataclasses import replace
from pathlib import Path

from apf_gcs.core.learned import Policy
from apf_gcs.core.mission import load_mission, packaged_missions
from apf_gcs.tools.offline import Disturbances, simulate
from apf_gcs.tools.scenarios import PAPER_SHAPES, scenario

LABELS = {"policy": "DAgger policy", "compared": "compared"}
SITL_SPEEDUP = {"ardupilot": 10, "px4": 5}


def fly(traj, model: str, output: str, law: str, policy: Policy | None, d: Disturbances):
    r = simulate(traj, output=output, model=model, law=law, policy=policy, disturbances=d)
    return r.metrics.rms_error_m, (r.net or {}).get("teacher_share", 0.0)


def offline(policies: dict[str, Policy], cases: list) -> list[dict]:
    """Each case flown by the teacher, the paper's law and every policy."""
    teacher = next(iter(policies.values())).teacher
    rows = []
    for name, traj, model, output, d in cases:
        row: dict = {"case": name, "teacher": fly(traj, model, output, teacher, None, d)[0],
                     "paper": fly(traj, model, output, "paper", None, d)[0]}
        for k, pol in policies.items():
            rms, net = fly(traj, model, output, teacher, pol, d)
            row[k] = {"rms": rms, "net": net}
        rows.append(row)
    return rows


def shapes() -> list:
    calm = Disturbances()
    cases = [(f"{s.replace('_', ' ')}, AR Drone, attitude", load_mission(packaged_missions()[s]), "ardrone",
              "attitude", calm) for s in PAPER_SHAPES]
    return cases + [(f"{s.replace('_', ' ')}, rigid body, velocity", load_mission(packaged_missions()[s]),
                     "rigid-body", "velocity", calm) for s in PAPER_SHAPES]


def held_out(teacher: str, first_seed: int, count: int) -> list:
    cases = []
    for seed in range(first_seed, first_seed + count):
        sc = replace(scenario(seed, paper_share=0.0), law=teacher)
        cases.append((f"random {seed}", sc.trajectory(), sc.model, sc.output,
                      Disturbances(wind_m_s=sc.wind_m_s, wind_from_deg=sc.wind_from_deg, gust_m_s=sc.gust_m_s,
                                   seed=sc.seed)))
    return cases


def random_summary(rows: list[dict], keys: list[str], teacher: str) -> dict:
    out: dict = {"paths": len(rows), "teacher": teacher,
                 "teacher_worse": sum(1 for r in rows if r["teacher"] > r["paper"]), "policies": []}
    for k in keys:
        ratios = sorted(r[k]["rms"] / r["teacher"] for r in rows if r["teacher"] > 0)
        nets = [r[k]["net"] for r in rows]
        out["policies"].append({
            "key": k, "label": LABELS[k], "median": statistics.median(ratios), "p90": ratios[int(0.9 * len(ratios))],
            "max": ratios[-1], "worse": sum(1 for r in rows if r[k]["rms"] > r["paper"]),
            "both_worse": sum(1 for r in rows if r[k]["rms"] > r["paper"] and r["teacher"] > r["paper"]),
            "net_median": statistics.median(nets), "net_mean": statistics.mean(nets)})
    return out


def sitl(policy_path: Path, teacher: str, kind: str) -> list[dict]:
    """The circle and the figure eight, the teacher then the policy, from a cold boot each."""
    from apf_gcs.testing.procs import MISSION_DIR, SITL_ALT_OFFSET_M, finish, gcs
    from apf_gcs.testing.sitl import flown

    flights = []
    for mission in ("circle", "figure_eight"):
        flight: dict = {"kind": kind, "mission": mission}
        for who, law in (("teacher", teacher), ("policy", f"learned:{policy_path}")):
            speedups: list[int] = []

            def one(sitl, law=law, mission=mission, speedups=speedups):
                speedups.append(sitl.speedup)
                with tempfile.TemporaryDirectory() as tmp:
                    return finish(gcs("--connect", sitl.connect, *sitl.failsafe_flags, "--sysid", str(sitl.sysid),
                                      "--mission", str(MISSION_DIR / f"{mission}.yaml"), "--speedup",
                                      str(sitl.speedup), "--alt-offset", str(SITL_ALT_OFFSET_M[kind]), "--law", law,
                                      "--duration", "120", "--no-record", log_dir=Path(tmp)), timeout_s=300)
            rc, s, _ = flown(kind, SITL_SPEEDUP[kind], 3, one)
            flight[who] = {"exit": rc, "rms": s.get("rms_error_m"), "net": (s.get("learned") or {}).get(
                "teacher_share", 0.0), "speedup": speedups[-1]}
            print(f"{kind} {mission} {who}: exit {rc}, RMS {s.get('rms_error_m')}, at speed-up {speedups[-1]}",
                  flush=True)
        flight["speedup"] = min(flight["teacher"]["speedup"], flight["policy"]["speedup"])
        flights.append(flight)
    return flights


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("policy", type=Path)
    ap.add_argument("--compare", type=Path)
    ap.add_argument("--compare-label", default="compared", help="what the tables call the compared policy")
    ap.add_argument("--random", type=int, default=100)
    ap.add_argument("--first-seed", type=int, default=1_000_000)
    ap.add_argument("--sitl", nargs="*", choices=("ardupilot", "px4"), default=None,
                    help="fly on these SITLs too (none named: ArduCopter)")
    ap.add_argument("--no-offline", action="store_true", help="the SITL flights alone")
    ap.add_argument("--json", type=Path, help="write the figures here, as docs/learning.md's tables read them")
    a = ap.parse_args()
    LABELS["compared"] = a.compare_label
    policies = {"policy": Policy.load(a.policy)}
    if a.compare:
        policies["compared"] = Policy.load(a.compare)
    teacher, keys = policies["policy"].teacher, list(policies)
    results: dict[str, dict] = {}
    if not a.no_offline:
        rows = offline(policies, shapes())
        results["learned-shapes"] = {"cases": rows, "policies": [{"key": k, "label": LABELS[k]} for k in keys]}
        for r in rows:
            print(f"{r['case']}: teacher {r['teacher']:.3f}, paper {r['paper']:.3f}, " + ", ".join(
                f"{k} {r[k]['rms']:.3f} ({r[k]['rms'] / r['teacher']:.2f}, net {100 * r[k]['net']:.1f} %)"
                for k in keys))
        summary = random_summary(offline(policies, held_out(teacher, a.first_seed, a.random)), keys, teacher)
        results["learned-random"] = summary
        print(json.dumps(summary, indent=1))
    if a.sitl is not None:
        results["learned-sitl"] = {"flights": [f for kind in (a.sitl or ["ardupilot"])
                                               for f in sitl(a.policy, teacher, kind)]}
    if a.json is not None:
        a.json.mkdir(parents=True, exist_ok=True)
        for name, content in results.items():
            (a.json / f"{name}.json").write_text(json.dumps(content, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
