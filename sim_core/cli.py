"""``mars-deploy``: the command line.

Exit codes: 0 a finished simulation whatever its status; 2 bad input (the message names the key or
value); 1 an internal error.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from .config import ConfigError, load_config, parse_set
from .model import BODY_NAMES, WING_NAMES
from .simulation import SimulationResult, simulate, with_design
from .trim import trim

EXIT_OK, EXIT_INTERNAL, EXIT_USAGE = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse's own errors exit 2 with a clear line
        self.print_usage(sys.stderr)
        print(f"mars-deploy: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def _config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE", help="YAML file overriding the shipped defaults")
    p.add_argument(
        "--set",
        dest="overrides",
        metavar="SECTION.KEY=VALUE",
        action="append",
        default=[],
        help="override one config value (repeatable), e.g. --set gust.speed_mps=0",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="mars-deploy", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    s = sub.add_parser("simulate", help="run one deployment and print its verdict")
    _config_args(s)
    s.add_argument("--F", type=float, help="deployment torque scale F (Eq. 1); default 0.7")
    s.add_argument("--t-sr", dest="T_SR", type=float, help="right-wing delay T_SR, s; default 1.0")
    s.add_argument("--out", metavar="DIR", help="write summary.json and timeseries.csv here")
    s.add_argument("--json", action="store_true", help="print the JSON summary on stdout")

    t = sub.add_parser("trim", help="print the deployed-glide trim")
    _config_args(t)
    t.add_argument("--json", action="store_true", help="print JSON")
    return parser


def _load(args: argparse.Namespace):
    return load_config(args.config, parse_set(args.overrides))


def _float_text(x: float) -> str:
    return repr(float(x))


def timeseries_csv(result: SimulationResult) -> str:
    cols = result.timeseries()
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    names = list(cols)
    w.writerow(names)
    data = np.column_stack([cols[n] for n in names])
    for row in data:
        w.writerow([_float_text(v) for v in row])
    return buf.getvalue()


def full_summary(result: SimulationResult) -> dict[str, Any]:
    """summary.json: the JSON summary plus what is needed to rebuild the mechanism elsewhere."""
    m = result.model
    d = result.summary()
    d["config"] = result.config.to_dict()
    d["T_aero_Nm"] = m.T_aero
    d["bodies"] = {
        name: {
            "mass_kg": float(m.masses[i]),
            "inertia_about_cg_body_frame_kgm2": m.inertia(i).tolist(),
        }
        for i, name in enumerate(BODY_NAMES)
    }
    d["hinges"] = {}
    for j, wing in enumerate(WING_NAMES):
        point, axis = m.hinge(j)
        d["hinges"][wing] = {
            "body": BODY_NAMES[j + 1],
            "point_in_A_frame_m": point.tolist(),
            "axis_in_A_frame": axis.tolist(),
            "I_about_hinge_kgm2": m.I_hinge[j],
        }
    d["frames"] = {
        "inertial": "X0 down, Y0 east, Z0 south (the paper's Euler reference); origin on the ground",
        "body": "origin at the body's CG; X forward, Y right, Z down; wings coincide with A when "
        "deployed",
        "hinge_axis": "positive rotation about the axis increases the deployment angle",
    }
    return d


def _write_outputs(out: Path, files: dict[str, str]) -> None:
    """Write every file to a temporary name first, then rename: nothing half written."""
    out.mkdir(parents=True, exist_ok=True)
    tmp = []
    try:
        for name, text in files.items():
            fd, path = tempfile.mkstemp(prefix=f".{name}.", dir=out)
            with os.fdopen(fd, "w") as fh:
                fh.write(text)
            tmp.append((path, out / name))
        for path, final in tmp:
            os.replace(path, final)
    finally:
        for path, _ in tmp:
            if os.path.exists(path):
                os.unlink(path)


def _verdict_line(result: SimulationResult) -> str:
    e = result.evaluation
    m = e.margins
    lt = {k: ("-" if v is None else f"{v:.3f} s") for k, v in e.lock_time.items()}
    line = (
        f"F={result.config.deployment.F:g} T_SR={result.config.deployment.T_SR:g} s: "
        f"{e.status.upper()}"
    )
    if e.failure_reason:
        line += f" ({e.failure_reason})"
    line += (
        f"; margins load factor {m['load_factor']:+.3f}, hinge moment {m['hinge_moment']:+.3f} "
        f"N m, wing bending {m['wing_bending']:+.3f} N m; locked right {lt['right']}, "
        f"left {lt['left']}; {result.wall_time * 1e3:.1f} ms"
    )
    return line


def cmd_simulate(args: argparse.Namespace) -> int:
    cfg = with_design(_load(args), args.F, args.T_SR)
    result = simulate(cfg)
    if args.out:
        summary = full_summary(result)
        _write_outputs(
            Path(args.out),
            {
                "summary.json": json.dumps(summary, indent=2) + "\n",
                "timeseries.csv": timeseries_csv(result),
            },
        )
    if args.json:
        print(json.dumps(result.summary(), indent=2))
    else:
        print(_verdict_line(result))
        if args.out:
            print(
                f"wrote {Path(args.out) / 'summary.json'} and {Path(args.out) / 'timeseries.csv'}"
            )
    return EXIT_OK


def cmd_trim(args: argparse.Namespace) -> int:
    cfg = _load(args)
    tr = trim(cfg)
    if args.json:
        print(json.dumps(tr.to_dict(), indent=2))
    else:
        print(
            f"deployed glide at {tr.height_m:g} m: alpha {tr.alpha_deg:.3f} deg, airspeed "
            f"{tr.airspeed:.3f} m/s, flight-path angle {tr.gamma_deg:.3f} deg"
        )
    return EXIT_OK


COMMANDS = {"simulate": cmd_simulate, "trim": cmd_trim}


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        return COMMANDS[args.command](args)
    except ConfigError as exc:
        print(f"mars-deploy: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("mars-deploy: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # an internal error: say so, exit 1
        print(f"mars-deploy: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    raise SystemExit(main())
