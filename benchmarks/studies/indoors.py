"""Flying without GPS on both real autopilots, against the same flights with GPS.

For each autopilot (ArduCopter SITL, PX4 SIH) and each mission, one cold boot
with the simulator's GPS off and docs/params/'s parameter file, the pose from
the motion-capture stand-in (apf_gcs.testing.mocap: the simulator's truth at
30 Hz, sigma 5 mm per axis, 20 ms late), and one cold boot with GPS and the
stock parameters; the same law and output (the defaults). With
``--robustness``, each mission again with a worse feed: 10 Hz, 100 ms late,
and 20 % of the samples lost (``--only-robustness``: those alone). With
``--match-delay``, the autopilot's delay parameter (EKF2_EV_DELAY, VISO_DELAY_MS)
is set to each feed's latency instead of the file's 20 ms; ``--repeat N`` flies
each robustness case N times.

Per flight: the tracking RMS (apf-gcs's, in the estimate it flew on), and the
estimate's horizontal distance from the truth in flight (median and p95; the
observer pairs LOCAL_POSITION_NED with the newest SIM_STATE or
HIL_STATE_QUATERNION, so up to a tenth of a second apart). The table: the
GPS-off RMS over the GPS one (the goal: at most 1.3).

    python benchmarks/studies/indoors.py [--missions circle,rectangle,...] [--speedup 5] [--robustness]
        [--only-robustness] [--autopilots ardupilot,px4] [--match-delay] [--repeat N]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

from apf_gcs.testing.mocap import fly_indoors
from apf_gcs.testing.procs import MISSION_NAMES, free_udp_port, sitl_missing

INSTANCE = 6
FEEDS = {"30 Hz, 20 ms, sigma 5 mm": {}, "10 Hz": {"rate_hz": 10.0}, "100 ms late": {"latency_s": 0.1},
         "20 % lost": {"drop": 0.2}}


DELAY_PARAM = {"ardupilot": "VISO_DELAY_MS", "px4": "EKF2_EV_DELAY"}


def one(kind: str, mission: str, speedup: int, gps: bool, match_delay: bool = False, **standin) -> dict:
    params = {DELAY_PARAM[kind]: round(1000 * standin.get("latency_s", 0.02))} if match_delay and not gps else {}
    with tempfile.TemporaryDirectory() as tmp:
        f = fly_indoors(kind, Path(tmp), free_udp_port(), speedup, INSTANCE, mission=mission, gps=gps,
                        params=params, **standin)
    s = f.summary or {}
    if f.rc != 0:  # why, on stderr (the table keeps its shape)
        print(f"{kind} {mission} {'gps' if gps else standin}: exit {f.rc}: {s.get('end_reason')}: {s.get('error')} | "
              f"{f.err.strip()[-600:]}", file=sys.stderr, flush=True)
    apart = sorted(f.apart_m or [float("nan")])
    return {"rc": f.rc, "rms": s.get("rms_error_m", float("nan")), "end": s.get("end_reason", f.err[-200:]),
            "apart_median": statistics.median(apart), "apart_p95": apart[int(0.95 * (len(apart) - 1))]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--missions", default=",".join(MISSION_NAMES))
    ap.add_argument("--speedup", type=int, default=5)
    ap.add_argument("--autopilots", default="ardupilot,px4")
    ap.add_argument("--robustness", action="store_true", help="also each mission at 10 Hz, 100 ms and 20 %% loss")
    ap.add_argument("--only-robustness", action="store_true", help="only those")
    ap.add_argument("--match-delay", action="store_true", help="the delay parameter set to each feed's latency")
    ap.add_argument("--repeat", type=int, default=1, help="fly each robustness case this many times")
    args = ap.parse_args()
    print("| autopilot | mission | feed | exit | RMS GPS off (m) | RMS GPS (m) | ratio | estimate-truth median / p95 "
          "GPS off (m) | GPS (m) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for kind in args.autopilots.split(","):
        if (why := sitl_missing(kind)) is not None:
            print(f"| {kind} | skipped: {why} |")
            continue
        for mission in args.missions.split(","):
            if not args.only_robustness:
                off, on = one(kind, mission, args.speedup, False), one(kind, mission, args.speedup, True)
                print(f"| {kind} | {mission} | {next(iter(FEEDS))} | {off['rc']} / {on['rc']} | {off['rms']:.3f} | "
                      f"{on['rms']:.3f} | {off['rms'] / on['rms']:.2f} | {off['apart_median']:.3f} / "
                      f"{off['apart_p95']:.3f} | {on['apart_median']:.3f} / {on['apart_p95']:.3f} |", flush=True)
            if args.robustness or args.only_robustness:
                for name, standin in [f for f in list(FEEDS.items())[1:] for _ in range(args.repeat)]:
                    r = one(kind, mission, args.speedup, False, args.match_delay, **standin)
                    print(f"| {kind} | {mission} | {name} | {r['rc']} | {r['rms']:.3f} | | | "
                          f"{r['apart_median']:.3f} / {r['apart_p95']:.3f} | |", flush=True)


if __name__ == "__main__":
    main()
