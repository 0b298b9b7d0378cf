"""The command line: ``apf-gcs`` (fly), ``apf-gcs simulate``, ``apf-gcs paper``, ``apf-gcs missions``.

Every user error ends in one line on stderr and a documented exit code:
2 bad flag, parameter file or mission; 3 no vehicle; 4 vehicle refused a
command; 5 a pilot took over; 130 interrupted before the flight started.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from apf_gcs.core.argtypes import OneLineParser
from apf_gcs.core.errors import ApfError, ConfigError


# --- simulate ------------------------------------------------------------------

def cmd_simulate(argv: list[str]) -> int:
    from . import config
    from apf_gcs.core.mission import load_mission
    from apf_gcs.core.metrics import window_warning
    from .offline import simulate
    from apf_gcs.core.preview import describe
    from .runlog import write_run

    p = config.parser("apf-gcs simulate", "Fly a mission offline against the AR Drone model.", config.SIMULATE)
    p.add_argument("mission", type=Path, help="mission YAML file, or a packaged mission's name (apf-gcs missions)")
    args = p.parse_args(argv)
    notes: list[str] = []
    values = config.resolve(args, config.SIMULATE, notes)
    for note in notes:
        print(f"apf-gcs: note: {note}", file=sys.stderr)
    law, scales = config.law_of(values)
    traj = load_mission(args.mission)
    try:
        res = simulate(traj, law, scales, values["control_period_s"], values["model_step_s"],
                       output=values["output"] or "attitude", fence=config.fence_of(values), model=values["model"],
                       airframe=values["airframe"], law=values["law"], preview=config.preview_of(values),
                       multirotor=config.multirotor_of(values), disturbances=config.disturbances_of(values))
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if values["output"] is None:
        print("apf-gcs: note: output attitude, the paper's (a flight's default is velocity: --output)",
              file=sys.stderr)
    out = values["out"] or Path("runs") / f"simulate-{traj.name}"
    output = values["output"] or "attitude"
    vehicle = "AR Drone 2.0 model" if values["model"] == "ardrone" else "rigid-body multirotor"
    airframe = values["airframe"] if values["airframe"] != "auto" else (
        "ardrone" if values["model"] == "ardrone" else "multirotor")
    stage = "" if output == "velocity" else f" ({airframe})"
    title = (f"{traj.name}: offline, {vehicle}, {output} output{stage}, "
             f"{describe(values['law'], law, config.preview_of(values))}")
    csv_path, png_path = write_run(out, traj.name, res.log, traj.start_delay_s, title,
                                   fmt=values["figure_format"])
    summary = {"mission": traj.name, **res.metrics.as_dict(), "csv": str(csv_path.resolve()),
               "png": str(png_path.resolve())}
    if (warning := window_warning(res.metrics, traj.start_delay_s)) is not None:
        print(f"apf-gcs: warning: {warning}", file=sys.stderr)
    if values["json"]:
        print(json.dumps(summary))
    else:
        m = res.metrics
        print(f"{traj.name}: RMS {m.rms_error_m:.3f} m, p95 {m.p95_error_m:.3f} m, max {m.max_error_m:.3f} m "
              f"over {m.duration_s:.0f} s (from {m.window_from_s:g} s; {m.steps} steps)\n  log  {csv_path}\n"
              f"  plot {png_path}")
    return 0


def cmd_missions(argv: list[str]) -> int:
    from apf_gcs.core.mission import load_mission, packaged_missions

    p = OneLineParser(prog="apf-gcs missions", description="List the packaged missions (fly one with --mission NAME).")
    p.parse_args(argv)
    for name, path in packaged_missions().items():
        traj = load_mission(path)
        about = traj.description.strip().splitlines()[0] if traj.description.strip() else ""
        print(f"{name:14} {traj.duration_s:6.0f} s  {about}")
    return 0


def cmd_paper(argv: list[str]) -> int:
    from .paper import reproduce

    p = OneLineParser(prog="apf-gcs paper", description="Regenerate the analogues of the paper's Figures 6-25.")
    p.add_argument("outdir", type=Path)
    p.add_argument("--format", choices=("png", "svg", "pdf"), default="png", help="the figures' file format (png)")
    args = p.parse_args(argv)
    rows = reproduce(args.outdir, fmt=args.format)
    print(f"{len(rows)} runs, {len({r['png'] for r in rows})} figures and metrics.md in {args.outdir}")
    return 0


def cmd_tune(argv: list[str]) -> int:
    from .tune import main as tune_main

    return tune_main(argv)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    commands = {"simulate": cmd_simulate, "paper": cmd_paper, "missions": cmd_missions, "tune": cmd_tune}
    try:
        if argv and argv[0] in commands:
            return commands[argv[0]](argv[1:])
        import asyncio

        from .live import fly_command

        return asyncio.run(fly_command(argv))  # the one asyncio.run of the project
    except ApfError as exc:
        print(f"apf-gcs: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("apf-gcs: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # whoever read our output left (| head): nothing of ours failed
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
