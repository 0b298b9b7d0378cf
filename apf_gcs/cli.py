"""The command line: ``apf-gcs`` (fly), ``apf-gcs simulate``, ``apf-gcs paper``.

Every user error ends in one line on stderr and a documented exit code:
2 bad flag, parameter file or mission; 3 no vehicle; 4 vehicle refused a
command; 5 a pilot took over; 130 interrupted before the flight started.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import yaml

from .errors import ApfError, ConfigError
from .law import LawParams, VehicleScales

# (flag, dest, default, help, allow_inf)
LAW_OPTIONS = (
    ("--v-max", "v_max_m_s", 3.78, "saturation of the gradient's length, eq. 13 [m/s]", False),
    ("--dead-zone", "dead_zone_m", 0.0, "dead-zone radius R [m]; 'inf' allowed", True),
    ("--k-yaw", "k_yaw", 1.0, "k_psi of eq. 20", False),
    ("--k-vh", "k_vh", 1.0, "k_Vh of eq. 19", False),
    ("--vcr-limit", "vcr_limit_m_s", 1.0, "upper limit of |V_Cr(x,y)|, eqs. 17-18 [m/s]", False),
    ("--min-course-speed", "min_course_speed_m_s", 0.0,
     "below this horizontal |V_C| the yaw command is zero [m/s]; 0 = the paper", False),
    ("--pitch-speed", "pitch_speed_m_s", 3.78, "speed of a full pitch command, eq. 18 [m/s]", False),
    ("--roll-speed", "roll_speed_m_s", 2.88, "speed of a full roll command, eq. 17 [m/s]", False),
)
LAW_FIELDS = {"v_max_m_s", "dead_zone_m", "k_yaw", "k_vh", "vcr_limit_m_s", "min_course_speed_m_s"}
SCALE_FIELDS = {"pitch_speed_m_s", "roll_speed_m_s"}


def number(allow_inf: bool = False, minimum: float | None = 0.0):
    """An argparse type: a finite (or, if allowed, infinite) number >= minimum."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if math.isnan(value) or (math.isinf(value) and not (allow_inf and value > 0)):
            raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
        if minimum is not None and value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum:g}, got {text!r}")
        return value

    return parse


class OneLineParser(argparse.ArgumentParser):
    """argparse that reports a bad flag in one line and exits 2."""

    def error(self, message: str):  # noqa: D401
        self.exit(2, f"{self.prog}: error: {message}\n")


def add_law_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("tracking law (Kownacki 2024)")
    for flag, dest, default, help_, allow_inf in LAW_OPTIONS:
        g.add_argument(flag, dest=dest, type=number(allow_inf), default=None, help=f"{help_} (default {default:g})")
    p.add_argument("--params", type=Path, help="YAML file setting any option by its dest name (flags win)")


def law_from_args(args: argparse.Namespace) -> tuple[LawParams, VehicleScales]:
    """LawParams and VehicleScales from the flags (after ``apply_params_file``)."""
    values = {dest: (getattr(args, dest) if getattr(args, dest) is not None else default)
              for _, dest, default, _, _ in LAW_OPTIONS}
    try:
        law = LawParams(**{k: v for k, v in values.items() if k in LAW_FIELDS})
        scales = VehicleScales(**{k: v for k, v in values.items() if k in SCALE_FIELDS})
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    return law, scales


def apply_params_file(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Fill every option the command line left unset from the YAML file named by
    --params (keys are the options' dest names, e.g. ``v_max_m_s``, ``rate_hz``).
    Each value goes through the option's own type and choices; flags win."""
    path = getattr(args, "params", None)
    if not path:
        return
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such parameter file") from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ConfigError(f"{path}: cannot read parameter file: {str(exc).splitlines()[0]}") from None
    if doc is None:
        return
    if not isinstance(doc, dict):
        raise ConfigError(f"{path}: a parameter file must be a mapping of option: value")
    actions = {a.dest: a for a in parser._actions if a.dest not in ("help", "params") and a.option_strings}
    for key, value in doc.items():
        action = actions.get(key)
        if action is None:
            raise ConfigError(f"{path}: {key}: unknown parameter (known: {', '.join(sorted(actions))})")
        if getattr(args, key) not in (None, False):
            continue  # the command line wins
        if action.nargs == 0:  # a store_true flag
            if not isinstance(value, bool):
                raise ConfigError(f"{path}: {key}: must be true or false, got {value!r}")
            setattr(args, key, value)
            continue
        if isinstance(value, (bool, dict, list)) or value is None:
            raise ConfigError(f"{path}: {key}: must be a single value, got {value!r}")
        text = str(value)
        try:
            converted = action.type(text) if action.type else text
        except (argparse.ArgumentTypeError, ValueError) as exc:
            raise ConfigError(f"{path}: {key}: {exc}") from None
        if action.choices is not None and converted not in action.choices:
            raise ConfigError(f"{path}: {key}: must be one of {', '.join(map(str, action.choices))}, got {value!r}")
        setattr(args, key, converted)


# --- simulate ------------------------------------------------------------------

def cmd_simulate(argv: list[str]) -> int:
    from .mission import load_mission
    from .offline import simulate
    from .runlog import write_run

    p = OneLineParser(prog="apf-gcs simulate", description="Fly a mission offline against the AR Drone model.")
    p.add_argument("mission", type=Path, help="mission YAML file")
    add_law_options(p)
    p.add_argument("--control-period", type=number(minimum=0.001), default=None, help="control period [s] (0.05)")
    p.add_argument("--model-step", type=number(minimum=0.0001), default=None, help="model step [s] (0.01)")
    p.add_argument("--output", choices=("attitude", "velocity"), default=None,
                   help="attitude: the law's commands drive the model (the paper); velocity: its velocity setpoint "
                        "goes through the simulator's onboard autopilot")
    p.add_argument("--out", type=Path, default=None, help="output folder (default runs/simulate-<mission>)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    args = p.parse_args(argv)
    apply_params_file(p, args)
    law, scales = law_from_args(args)
    traj = load_mission(args.mission)
    try:
        res = simulate(traj, law, scales, args.control_period or 0.05, args.model_step or 0.01,
                       output=args.output or "attitude")
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    out = args.out or Path("runs") / f"simulate-{traj.name}"
    csv_path, png_path = write_run(out, traj.name, res.log, traj.start_delay_s)
    summary = {"mission": traj.name, **res.metrics.as_dict(), "csv": str(csv_path), "png": str(png_path)}
    if args.json:
        print(json.dumps(summary))
    else:
        m = res.metrics
        print(f"{traj.name}: RMS {m.rms_error_m:.3f} m, p95 {m.p95_error_m:.3f} m, max {m.max_error_m:.3f} m "
              f"over {m.duration_s:.0f} s ({m.steps} steps)\n  log  {csv_path}\n  plot {png_path}")
    return 0


def cmd_paper(argv: list[str]) -> int:
    from .paper import reproduce

    p = OneLineParser(prog="apf-gcs paper", description="Regenerate the analogues of the paper's Figures 6-25.")
    p.add_argument("outdir", type=Path)
    args = p.parse_args(argv)
    rows = reproduce(args.outdir)
    print(f"{len(rows)} runs, {len({r['png'] for r in rows})} figures and metrics.md in {args.outdir}")
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    commands = {"simulate": cmd_simulate, "paper": cmd_paper}
    try:
        if argv and argv[0] in commands:
            return commands[argv[0]](argv[1:])
        from .fly import cmd_fly

        return cmd_fly(argv)
    except ApfError as exc:
        print(f"apf-gcs: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("apf-gcs: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
