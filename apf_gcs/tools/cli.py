"""The command line: ``apf-gcs`` (fly), ``apf-gcs simulate``, ``apf-gcs paper``, ``apf-gcs missions``.

Every user error ends in one line on stderr and a documented exit code
(docs/reference.md): 2 bad flag, parameter file or mission; 3 no vehicle;
4 vehicle refused a command; 5 a pilot took over; 6 target lost; 130
interrupted.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from apf_gcs.core.argtypes import OneLineParser
from apf_gcs.core.errors import ApfError, ConfigError
from apf_gcs.core.kinds import Airframe, EndAction, Output


# --- simulate ------------------------------------------------------------------
def simulate_landing(traj, opts) -> int:
    """``simulate --end land-on-target``: one offline landing on the mission's point; exit 10 if none."""
    from .landing_sim import LandingCase, land_offline

    d = opts.disturbances
    if opts.model != "rigid-body":
        print("apf-gcs: note: a landing flies the rigid-body multirotor (the AR Drone model has no ground)",
              file=sys.stderr)
    case = LandingCase(wind_m_s=d.wind_m_s, wind_from_deg=d.wind_from_deg, gust_m_s=d.gust_m_s,
                       pad_noise_m=d.target_noise_m, latency_s=opts.pad_latency_s, track_s=opts.land_after_s,
                       seed=int(d.disturbance_seed))
    run = land_offline(traj, case, opts.landing.params(), law=opts.law.name("preview"),
                       control_period_s=opts.control_period_s, model_step_s=opts.model_step_s,
                       law_params=opts.law.params())
    doc = {"mission": traj.name, "landing": run.as_dict()}
    if opts.json:
        print(json.dumps(doc, allow_nan=False, default=str))
    else:
        how = (f"touched down {run.error_m:.3f} m from the pad's centre at {-run.vertical_speed_m_s:.2f} m/s"
               if run.error_m == run.error_m else "no touchdown")
        print(f"{traj.name}: landing {run.result} after {run.attempts} attempt(s): {how}"
              + (f"; {run.failure}" if run.failure else ""))
    return 0 if run.landed else 10



def cmd_simulate(argv: list[str]) -> int:
    from apf_gcs import __version__
    from apf_gcs.core import options
    from apf_gcs.core.metrics import window_warning
    from apf_gcs.core.mission import load_mission
    from apf_gcs.core.metrics import COL
    from apf_gcs.core.obstacles import clearance_record
    from apf_gcs.core.preview import describe

    from .config import SimulateOptions, elsewhere
    from .summary import margin_entered
    from .offline import simulate_options
    from .runlog import write_run

    p = options.parser(SimulateOptions, "apf-gcs simulate", "Fly a mission offline against the AR Drone model.",
                       __version__)
    notes: list[str] = []
    opts = options.resolve(SimulateOptions, p.parse_args(argv), "simulate", notes, elsewhere(SimulateOptions))
    for note in notes:
        print(f"apf-gcs: note: {note}", file=sys.stderr)
    assert opts.mission is not None  # a positional argument: argparse asked for it
    traj = load_mission(opts.mission)
    from .recording import INSTALL, available

    if opts.view != "none" and (not available() or opts.end_action == EndAction.LAND_ON_TARGET or traj.formation):
        raise ConfigError(f"--view {opts.view} needs Rerun's viewer: {INSTALL}" if not available() else
                          f"--view {opts.view}: a single run's (not a landing's or a formation's, yet)")
    if opts.end_action == EndAction.LAND_ON_TARGET:
        return simulate_landing(traj, opts)
    if traj.formation is not None:
        from .formation_sim import simulate_formation_command

        return simulate_formation_command(traj, opts, opts.out or Path("runs") / f"simulate-{traj.name}")
    res = simulate_options(traj, opts)
    if opts.output is None:
        print("apf-gcs: note: output attitude, the paper's (a flight's default is velocity: --output)",
              file=sys.stderr)
    out = opts.out or Path("runs") / f"simulate-{traj.name}"
    output = opts.output or "attitude"
    vehicle = "AR Drone 2.0 model" if opts.model == "ardrone" else "rigid-body multirotor"
    airframe = opts.airframe if opts.airframe != Airframe.AUTO else (
        Airframe.ARDRONE if opts.model == "ardrone" else Airframe.MULTIROTOR)
    stage = "" if output == Output.VELOCITY else f" ({airframe})"
    title = (f"{traj.name}: offline, {vehicle}, {output} output{stage}, "
             f"{describe(opts.law.name(), opts.law.params(), opts.stage.preview(opts.law, opts.law.name()))}")
    csv_path, png_path = write_run(out, traj.name, res.log, traj.start_delay_s, title, fmt=opts.figure_format,
                                   obstacles=traj.obstacles)
    summary = {"mission": traj.name, **res.metrics.as_dict(), "csv": str(csv_path.resolve()),
               "png": str(png_path.resolve())}
    if res.net is not None:  # --law learned:MODEL: who flew how much, and why the net took over
        summary["learned"] = res.net
    if traj.obstacles:
        DRONE_COLS = [COL["drone_e_m"], COL["drone_n_m"], COL["drone_u_m"]]  # noqa: N806
        summary["obstacles"] = {"count": len(traj.obstacles), "ignored": bool(opts.ignore_obstacles),
                                **clearance_record(res.log[:, COL["t_s"]], res.log[:, DRONE_COLS], traj.obstacles)}
    if available():  # the run as a recording, as a flight's (docs/viewing.md)
        from .live import mission_path
        from .replay import cmd_view, record_offline

        rrd = record_offline(out, traj.name, res.log, mission_path(traj, 0.0), traj.obstacles)
        summary["recording"] = str(rrd.resolve())
        if opts.view != "none":
            cmd_view([str(rrd), "--view", opts.view, "--view-bind", opts.view_bind])
    if (warning := window_warning(res.metrics, traj.start_delay_s)) is not None:
        print(f"apf-gcs: warning: {warning}", file=sys.stderr)
    if opts.json:
        print(json.dumps(summary))
    else:
        m = res.metrics
        print(f"{traj.name}: RMS {m.rms_error_m:.3f} m, p95 {m.p95_error_m:.3f} m, max {m.max_error_m:.3f} m "
              f"over {m.duration_s:.0f} s (from {m.window_from_s:g} s; {m.steps} steps)\n  log  {csv_path}\n"
              f"  plot {png_path}")
    entered = None if opts.ignore_obstacles else margin_entered(summary.get("obstacles"))
    if entered is not None:
        print(f"apf-gcs: error: {entered}", file=sys.stderr)
        return entered.exit_code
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
    from apf_gcs import __version__
    from apf_gcs.core import options

    from .config import PaperOptions
    from .paper import reproduce

    p = options.parser(PaperOptions, "apf-gcs paper", "Regenerate the analogues of the paper's Figures 6-25.",
                       __version__)
    opts = options.resolve(PaperOptions, p.parse_args(argv), "paper")
    assert opts.outdir is not None  # a positional argument: argparse asked for it
    rows = reproduce(opts.outdir, fmt=opts.figure_format)
    print(f"{len(rows)} runs, {len({r['png'] for r in rows})} figures and metrics.md in {opts.outdir}")
    return 0


def cmd_tune(argv: list[str]) -> int:
    from .tune import main as tune_main

    return tune_main(argv)


def cmd_dataset(argv: list[str]) -> int:
    from .dataset import main as dataset_main

    return dataset_main(argv)


def cmd_train(argv: list[str]) -> int:
    from .train import main as train_main

    return train_main(argv)


def cmd_view(argv: list[str]) -> int:
    from .replay import cmd_view as view

    return view(argv)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    commands = {"simulate": cmd_simulate, "paper": cmd_paper, "missions": cmd_missions, "tune": cmd_tune,
                "view": cmd_view, "dataset": cmd_dataset, "train": cmd_train}
    try:
        if argv and argv[0] in commands:
            return commands[argv[0]](argv[1:])
        import asyncio

        from .formation_live import formation_command
        from .live import fly_command

        flight = formation_command(argv[1:]) if argv and argv[0] == "formation" else fly_command(argv)
        return asyncio.run(flight)  # the one asyncio.run of the project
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
