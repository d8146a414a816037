"""``mars-deploy``: the command line.

Exit codes, one rule for every command of this module:

* 0: the command did its work. A finished simulation exits 0 whatever its status (success,
  danger or failure), and so do a grid and a Monte Carlo whose runs fail.
* 1: the command ran, but what it was asked for does not hold or does not exist: the expected
  verdict of ``simulate --scenario`` is not met; the flight software failed (a sequencer raised,
  or issued a command that cannot be carried out: "mars-deploy: error: flight software ...",
  naming the sequencer, the exception and its file:line; such a run is never stored as a physical
  failure); the trim has no solution. Also an internal error ("mars-deploy: internal error: ...").
* 2: bad input, refused before any work: the message names the option, the config key or the
  file, and the bad value; nothing is written.
* 128 + N: stopped by signal N (130 Ctrl-C, 143 SIGTERM, 129 SIGHUP): "interrupted"; a grid or a
  Monte Carlo keeps every finished run in its store, and the same command resumes it.
"""

from __future__ import annotations

import argparse
import csv
import errno
import io
import json
import math
import os
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .config import (
    Config,
    ConfigError,
    add_layer_args,
    parse_set,
    preset_summary,
    presets,
)
from .expectations import miss_report
from .fileio import check_output_dir, check_output_file, write_files_atomically
from .interface.names import BODY_NAMES, WING_NAMES
from .interrupts import exit_code_of, interrupt_on_signals
from .scenario import TIMEOUT_MAX_S, Scenario, load_scenario_ref, run_config
from .sequencers import SequencerError, answer_limit, check_sequencer

if TYPE_CHECKING:
    from .simulation import SimulationResult

# The commands import the simulation when they run one (numba, 0.3 s): `graph`, `fsil`, `mcap`
# and the analysis of a stored grid start without it.

EXIT_OK, EXIT_INTERNAL, EXIT_USAGE = 0, 1, 2
EXIT_NOT_MET = 1  # the command ran; its expectation, flight software or solution failed


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse's own errors exit 2 with a clear line
        self.print_usage(sys.stderr)
        print(f"mars-deploy: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def _config_args(p: argparse.ArgumentParser) -> None:
    add_layer_args(p)
    p.add_argument(
        "--scenario",
        metavar="FILE",
        help="scenario YAML (docs/fsil.md): overrides, dispersions, faults, seed, sequencer; "
        "applied after --config, before --set; SUITE.yaml::NAME picks one scenario of a suite",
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
    s.add_argument("--mcap", metavar="FILE", help="also write the run as MCAP (the graph's topics)")
    s.add_argument(
        "--sequencer",
        metavar="S",
        help="fixed, closed_loop or module:Class (sets flight_software.sequencer)",
    )
    s.add_argument(
        "--timeout",
        type=float,
        default=None,
        help="s of wall time each answer of the flight software may take (default: the "
        "scenario's timeout:, else none); past it, a no_answer error naming where it was",
    )

    t = sub.add_parser("trim", help="print the deployed-glide trim")
    _config_args(t)
    t.add_argument("--json", action="store_true", help="print JSON")

    g = sub.add_parser(
        "grid",
        help="sigma-level robustness grid (resumable); report, rescore, paper-check a store",
        description="Run the sensitivity-method grid of the paper (Secs. 4-6) into a resumable "
        "store, then write its report. 'grid report DIR' rewrites the report of a store; "
        "'grid rescore DIR --set evaluation.load_factor=...' (or limits.*) writes the report of "
        "another evaluation-only choice without simulating again, into DIR/rescored/...; "
        "'grid paper-check DIR' checks the paper's Sec. 6 statements (docs/paper_check.md).",
    )
    g.add_argument(
        "action",
        nargs="?",
        choices=["run", "report", "rescore", "paper-check", "mc-check", "scenario"],
        default="run",
        help="run a grid (default); or, on a store DIR: report, rescore, paper-check, mc-check "
        "(Monte Carlo at every design point against its sigma levels), scenario (the scenario "
        "YAML of one stored run: --F, --t-sr, --dispersion)",
    )
    g.add_argument("dir", nargs="?", help="with an action other than run: the store directory")
    _config_args(g)
    g.add_argument("--F", dest="F_range", default="0:1.5:21", help="start:stop:count or list")
    g.add_argument("--t-sr", dest="T_SR_range", default="0:2:21", help="start:stop:count or list")
    g.add_argument(
        "--samples",
        type=int,
        default=50,
        help="mc-check: samples of each dispersion and joint samples at every design point",
    )
    g.add_argument(
        "--joint-samples",
        type=int,
        default=None,
        help="mc-check: joint samples of all dispersions at every point (default: --samples; "
        "0: none)",
    )
    g.add_argument("--seed", type=int, default=1, help="mc-check: the samples' seed (>= 0)")
    g.add_argument(
        "--dispersion",
        metavar="NAME=+1|-1",
        help="scenario: the run of that dispersion's step on that side (default: the nominal run)",
    )
    g.add_argument(
        "--write",
        metavar="FILE",
        help="scenario: write the scenario YAML to FILE (default: print it)",
    )
    _exec_args(g, "runs/grid")
    g.add_argument("--no-report", action="store_true", help="skip the report after the run")
    g.add_argument("--json", action="store_true", help="paper-check: print the statements as JSON")

    m = sub.add_parser(
        "montecarlo",
        help="Monte Carlo of the dispersions at one design point; the scenario of a sample",
        description="Run Monte Carlo samples into a resumable store; 'montecarlo scenario DIR "
        "--sample K' writes the scenario YAML of the stored sample K (docs/fsil.md).",
    )
    m.add_argument(
        "action", nargs="?", choices=["run", "scenario"], default="run", help="run (default)"
    )
    m.add_argument("dir", nargs="?", help="scenario: the store directory")
    _config_args(m)
    m.add_argument("--F", type=float, default=None, help="design point F (run: 0.7)")
    m.add_argument("--t-sr", dest="T_SR", type=float, default=None, help="T_SR, s (run: 1.0)")
    m.add_argument("--samples", type=int, help="run: samples (per dispersion unless --joint)")
    m.add_argument("--joint", action="store_true", help="sample all dispersions together")
    m.add_argument("--seed", type=int, default=None, help="the samples' seed (run: 1)")
    m.add_argument("--sample", type=int, help="scenario: the sample number (0-based)")
    m.add_argument(
        "--dispersion", help="scenario: the series' dispersion (joint or a name), if several"
    )
    m.add_argument(
        "--write", metavar="FILE", help="scenario: write the YAML to FILE (default: print it)"
    )
    m.add_argument("--json", action="store_true", help="print the JSON summary on stdout")
    _exec_args(m, "runs/montecarlo")

    pr = sub.add_parser(
        "presets",
        help="list the shipped named configurations (--preset NAME)",
        description="The shipped presets: each a named model laid over the defaults by --preset "
        "NAME (or taken by --config FILE); with NAME, print that preset's file.",
    )
    pr.add_argument("name", nargs="?", help="print this preset's YAML")
    pr.add_argument("--json", action="store_true", help="print names, summaries and paths")
    _load_plugins(sub)
    return parser


PLUGIN_GROUP = "marsdeploy.commands"  # packages add sub-commands here (e.g. marsdeploy_ros: graph)


def _load_plugins(sub) -> None:
    """Sub-commands of other installed packages; sim_core itself imports no ROS."""
    from importlib.metadata import entry_points

    # by name, the first of each name: the order the environment lists installed packages in
    # (site-packages, an editable install, a colcon overlay) must not change the command list
    found: dict = {}
    for ep in entry_points(group=PLUGIN_GROUP):
        found.setdefault(ep.name, ep)
    for ep in (found[name] for name in sorted(found)):
        if ep.name in ("simulate", "trim", "grid", "montecarlo", "presets"):
            continue
        try:
            handler = ep.load()(sub)  # one handler, or {name: handler} for several commands
            COMMANDS.update(handler if isinstance(handler, dict) else {ep.name: handler})
        except Exception as exc:  # a broken plugin must not break the core commands
            print(f"mars-deploy: warning: command '{ep.name}' unavailable: {exc}", file=sys.stderr)


def _exec_args(p: argparse.ArgumentParser, default_out: str) -> None:
    p.add_argument("--workers", type=int, default=None, help="local processes (default: all cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler, e.g. tcp://host:8786")
    p.add_argument(
        "--out", default=default_out, metavar="DIR", help=f"store directory ({default_out})"
    )


def _load(args: argparse.Namespace) -> tuple[Config, Scenario | None]:
    """The configuration (defaults, --config, --scenario, --set, --sequencer) and the scenario."""
    overrides = parse_set(args.overrides)
    if getattr(args, "sequencer", None):
        overrides["flight_software.sequencer"] = args.sequencer
    preset = getattr(args, "preset", None)
    scenario = None
    if getattr(args, "scenario", None):
        scenario = load_scenario_ref(args.scenario, "--scenario")
    cfg = run_config(scenario, preset=preset, config=args.config, overrides=overrides)
    return cfg, scenario


def _check_sequencer(cfg: Config) -> None:
    """Load the configured sequencer once before any run: a bad name, a missing module or class
    is a ConfigError (exit 2), an exception of the user's module a SequencerError (exit 1)."""
    check_sequencer(cfg)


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


def _verdict_line(result: SimulationResult) -> str:
    e = result.evaluation
    m = e.margins
    d = result.config.deployment
    lt = {k: ("-" if v is None else f"{v:.3f} s") for k, v in e.lock_time.items()}
    rt = {k: ("-" if v is None else f"{v:.3f} s") for k, v in result.release_times().items()}
    line = f"F={d.F:g}: {e.status.upper()}"
    if e.failure_reason:
        line += f" ({e.failure_reason}; cause: {_cause_text(e)})"
    slack = "-" if e.lock_slack_s is None else f"{e.lock_slack_s:.3f} s"
    line += (
        f"; margins load factor {m['load_factor']:+.3f}, hinge moment {m['hinge_moment']:+.3f} "
        f"N m, wing bending {m['wing_bending']:+.3f} N m; released right {rt['right']}, left "
        f"{rt['left']} (configured schedule T_SR {d.T_SR:g} s, T_SL {d.T_SL:g} s); locked right "
        f"{lt['right']}, left {lt['left']}; lock slack {slack}; {result.wall_time * 1e3:.1f} ms"
    )
    return line


def _cause_text(e) -> str:
    """The failure cause, with the state at the end of each wing that decided it."""
    from .interface.names import NOT_RELEASED

    wings = []
    for w, end in e.wing_end.items():
        cause = end.get("cause")
        if cause is None:
            continue
        own = "" if cause == e.failure_cause else f" {cause}"
        if cause == NOT_RELEASED:
            wings.append(f"{w} wing never released")
            continue
        ttl = end["time_to_lock_s"]
        lock = "not moving towards the lock" if ttl is None else f"{ttl:.2f} s from the lock"
        wings.append(
            f"{w} wing{own} at {end['theta_deg']:.1f} deg, {end['rate_deg_s']:.1f} deg/s, {lock}"
        )
    return e.failure_cause + (f": {'; '.join(wings)}" if wings else "")


def cmd_simulate(args: argparse.Namespace) -> int:
    from .simulation import simulate, with_design

    if args.out:
        check_output_dir(args.out, "--out")
    if args.mcap:
        check_output_file(args.mcap, "--mcap")
    cfg, scenario = _load(args)
    cfg = with_design(cfg, args.F, args.T_SR)
    _check_sequencer(cfg)
    # a scenario's events and signals are those of the messages a graph run publishes, the
    # sensors' among them
    traced = scenario is not None and scenario.expect.needs_trace
    limit = args.timeout if args.timeout is not None else (scenario and scenario.timeout)
    if limit is not None and not (math.isfinite(limit) and 0 < limit <= TIMEOUT_MAX_S):
        raise ConfigError(f"--timeout must be a number of seconds in (0, {TIMEOUT_MAX_S:g}]")
    try:
        with answer_limit(limit):  # each answer of the flight software: no_answer past it
            result = simulate(cfg, record_sensors=bool(args.mcap) or traced)
    except SequencerError as exc:  # no verdict: with --json, the error as JSON (then exit 1)
        if args.json:
            out: dict[str, Any] = {"error": exc.to_dict()}
            if scenario is not None:
                out["scenario"] = {"name": scenario.name, "met": False, "error": str(exc)}
            print(json.dumps(out, indent=2))
        raise
    if args.mcap:
        from .interface.ros2msg import DefinitionNotFoundError
        from .recording import write_mcap

        try:
            write_mcap(result, args.mcap)
        except DefinitionNotFoundError as exc:
            raise ConfigError(f"--mcap needs the ROS 2 message packages: {exc}") from None
    if args.out:
        summary = full_summary(result)
        write_files_atomically(
            Path(args.out),
            {
                "summary.json": json.dumps(summary, indent=2) + "\n",
                "timeseries.csv": timeseries_csv(result),
            },
        )
    misses = None
    if scenario is not None:  # the scenario's expectations: exit 1 when one is not met
        trace = None
        if traced:
            from .recording import simulation_messages
            from .trace import trace_from_messages

            trace = trace_from_messages(simulation_messages(result))
        misses = scenario.expect.misses(result.evaluation.to_dict(), trace)
    if args.json:
        summary = result.summary()
        if scenario is not None:
            summary["scenario"] = {
                "name": scenario.name,
                "expect": scenario.expect.to_dict(),
                "met": not misses,
                "misses": [m.to_dict() for m in misses],
            }
        print(json.dumps(summary, indent=2))
    else:
        print(_verdict_line(result))
        if args.out:
            print(
                f"wrote {Path(args.out) / 'summary.json'} and {Path(args.out) / 'timeseries.csv'}"
            )
    if scenario is not None:
        print(f"scenario {scenario.name}: " + miss_report(misses), file=sys.stderr)
        return EXIT_NOT_MET if misses else EXIT_OK
    return EXIT_OK


def cmd_trim(args: argparse.Namespace) -> int:
    from .trim import TrimError, trim

    cfg, _ = _load(args)
    try:
        tr = trim(cfg)
    except TrimError as exc:  # the solution, not the input
        print(f"mars-deploy: error: {exc}", file=sys.stderr)
        return EXIT_NOT_MET
    if args.json:
        print(json.dumps(tr.to_dict(), indent=2))
    else:
        print(
            f"deployed glide at {tr.height_m:g} m: alpha {tr.alpha_deg:.3f} deg, airspeed "
            f"{tr.airspeed:.3f} m/s, flight-path angle {tr.gamma_deg:.3f} deg"
        )
    return EXIT_OK


def _prepare_run(args: argparse.Namespace, cfg: Config):
    """What grid and montecarlo check before the store is touched: --workers, --out, the
    sequencer (loaded once), --scheduler (its address, then connected). Returns the connected
    Dask client, or None for local processes."""
    from .robustness.runner import check_scheduler, check_workers, connect_scheduler

    check_workers(args.workers)
    check_output_dir(args.out, "--out")
    if args.scheduler is not None:
        check_scheduler(args.scheduler)
    _check_sequencer(cfg)
    return connect_scheduler(args.scheduler) if args.scheduler is not None else None


def _design_values(cfg: Config, values: list[float], key: str, option: str) -> None:
    """Each value of a grid axis within the bounds of its config key (the bounds are an
    interval, so its least and greatest value tell): a ConfigError naming the option."""
    try:
        for v in (min(values), max(values)):
            cfg.replace(**{key: v})
    except ConfigError as exc:
        raise ConfigError(f"{option}: {exc}") from None


def _rescored_dir(store_dir: Path, overrides: dict[str, Any]) -> Path:
    label = ",".join(f"{k}={v}" for k, v in sorted(overrides.items())) or "as-stored"
    return store_dir / "rescored" / label.replace("/", "_")


def cmd_grid(args: argparse.Namespace) -> int:
    from .robustness.analysis import PAPER_CHOICE, analyse_grid, point_sigma
    from .robustness.report import write_report
    from .robustness.runner import (
        check_grid_size,
        execute,
        grid_jobs,
        parse_range,
        sensitivity_jobs,
        unique,
    )
    from .robustness.store import Store

    out_dir = None
    if args.action == "mc-check":
        return _mc_check(args)
    if args.action == "scenario":
        return _grid_scenario(args)
    if args.action in ("report", "rescore", "paper-check"):
        if not args.dir:
            raise ConfigError(
                f"grid {args.action} needs the store directory: mars-deploy grid {args.action} DIR"
            )
        overrides = parse_set(args.overrides)
        if args.config or args.scenario or args.preset:
            raise ConfigError(
                f"grid {args.action}: --preset, --config and --scenario do not apply to a "
                "stored grid; give evaluation-only changes with --set"
            )
        if args.action == "report" and overrides:
            raise ConfigError(
                "grid report writes the store's own report; use 'grid rescore DIR "
                "--set ...' for another evaluation choice"
            )
        store = Store.open_existing(args.dir, overrides)
        if store.model_differs:
            print(
                f"note: '{store.path}' was made by another version of the model's code or "
                "table; its runs are read as stored",
                file=sys.stderr,
            )
        cfg = store.cfg
        grid = json.loads(store.meta().get("grid", "null") or "null")
        if grid is None:
            raise ConfigError(f"store '{store.path}' has no grid run")
        Fs, Ts = grid["F"], grid["T_SR"]
        if args.action == "rescore" or (args.action == "paper-check" and overrides):
            out_dir = _rescored_dir(store.dir, overrides)
    else:
        if args.dir:
            raise ConfigError(
                f"unexpected argument '{args.dir}' (did you mean 'grid report {args.dir}'?)"
            )
        cfg, _ = _load(args)
        Fs = parse_range(args.F_range, "--F").tolist()
        Ts = parse_range(args.T_SR_range, "--t-sr").tolist()
        check_grid_size(len(Fs), len(Ts))
        _design_values(cfg, Fs, "deployment.F", "--F")
        _design_values(cfg, Ts, "deployment.T_SR", "--t-sr")
        client = _prepare_run(args, cfg)
        store = Store(args.out, cfg)
        with store.db:
            store.set_meta("grid", json.dumps({"F": Fs, "T_SR": Ts}))
        jobs = grid_jobs(cfg, Fs, Ts) + sensitivity_jobs(cfg, *PAPER_CHOICE)  # the paper's point
        execute(cfg, unique(jobs), store, args.workers, client, label="grid")
        if args.no_report:
            print(f"results in {store.path}")
            return EXIT_OK
    records = store.records("sens")
    try:
        result = analyse_grid(cfg, records, Fs, Ts)
    except KeyError as exc:  # an interrupted grid: a run of it is not in the store yet
        raise ConfigError(
            f"store '{store.path}' lacks runs of its grid (first missing: {exc.args[0]}); run "
            "the same grid again to complete it"
        ) from None
    try:
        paper = point_sigma(cfg, *PAPER_CHOICE, {r.run_key: r for r in records})
    except KeyError:
        paper = None
    out_dir = out_dir or store.dir
    out_dir.mkdir(parents=True, exist_ok=True)
    if args.action == "paper-check":
        return _paper_check(result, paper, out_dir, args.json)
    summary = write_report(result, out_dir, cfg.robustness.sigma_target, paper_point=paper)
    rec = summary["recommended"]
    dp = summary["checks"]["design_point"]
    print(f"report: {out_dir / 'report.md'}, {out_dir / 'design_points.csv'} and figures")
    target = cfg.robustness.sigma_target
    if rec["meets_target"]:
        print(
            f"recommended (sigma target {target:g}): F={rec['F']:g}, T_SR={rec['T_SR']:g} s, "
            f"n_min_total {rec['n_min_total']:.2f}"
        )
    else:  # nothing is recommended: a point that fails is not a recommendation
        print(
            f"no design point meets the sigma target {target:g} (its grid neighbours included): "
            f"none recommended; the highest neighbourhood minimum "
            f"{rec['neighbourhood_min']:.2f} at F={rec['F']:g}, T_SR={rec['T_SR']:g} s "
            f"(status {rec['status']})"
        )
    print(
        f"paper's choice F={dp['F']:g}, T_SR={dp['T_SR']:g} s: n_min_total "
        f"{dp['n_min_total']:.2f} ({dp['V_contributing']} / {dp['E_contributing']})"
    )
    checks = summary.get("paper_check")
    if checks:
        print(
            f"paper check: {sum(c['passed'] for c in checks)} of {len(checks)} statements hold "
            f"({out_dir / 'paper_check.json'})"
        )
    return EXIT_OK


def _mc_check(args: argparse.Namespace) -> int:
    """``grid mc-check DIR``: Monte Carlo at every point of a stored grid (its runs resumable in
    the store), against the first-order levels (sim_core.robustness.mc_check)."""
    from .robustness import mc_check
    from .robustness.analysis import MAX_SAMPLES, PAPER_CHOICE, analyse_grid, point_sigma
    from .robustness.runner import execute
    from .robustness.store import Store

    if not args.dir:
        raise ConfigError("grid mc-check needs the store directory: mars-deploy grid mc-check DIR")
    if args.config or args.scenario or args.overrides or args.preset:
        raise ConfigError(
            "grid mc-check runs the store's own configuration: no --preset/--config/--set"
        )
    if not 1 <= args.samples <= MAX_SAMPLES:
        raise ConfigError(f"--samples must lie in 1..{MAX_SAMPLES}, got {args.samples}")
    joint = args.samples if args.joint_samples is None else args.joint_samples
    if not 0 <= joint <= MAX_SAMPLES:
        raise ConfigError(f"--joint-samples must lie in 0..{MAX_SAMPLES}, got {joint}")
    if args.seed < 0:
        raise ConfigError(f"--seed must be >= 0, got {args.seed}")
    store = Store.open_existing(args.dir)
    cfg = store.cfg
    grid = json.loads(store.meta().get("grid", "null") or "null")
    if grid is None:
        raise ConfigError(f"store '{store.path}' has no grid run")
    Fs, Ts = grid["F"], grid["T_SR"]
    try:
        result = analyse_grid(cfg, store.records("sens"), Fs, Ts)
    except KeyError as exc:
        raise ConfigError(
            f"store '{store.path}' lacks runs of its grid (first missing: {exc.args[0]}); run "
            "the same grid again to complete it"
        ) from None
    client = _prepare_run(args, cfg)
    jobs = mc_check.check_jobs(cfg, Fs, Ts, args.samples, joint, args.seed)
    try:  # the paper's design point too, when the store has its sigma levels
        design_ps = point_sigma(cfg, *PAPER_CHOICE, {r.run_key: r for r in store.records("sens")})
        if PAPER_CHOICE[0] not in Fs or PAPER_CHOICE[1] not in Ts:  # else among the grid's
            jobs += mc_check.point_jobs(cfg, *PAPER_CHOICE, args.samples, joint, args.seed)
    except KeyError:
        design_ps = None
    execute(cfg, jobs, store, args.workers, client, label="mc-check")
    records = {r.run_key: r for r in store.records("mc")}
    rows = mc_check.analyse(cfg, result, records, args.samples, joint, args.seed)
    modes = mc_check.modes_of(result.dispersions, joint)
    design = None
    if design_ps is not None:
        at = (*PAPER_CHOICE, design_ps, result.dispersions)
        design = mc_check.point_row(cfg, *at, records, args.samples, joint, args.seed)
    out = store.dir / mc_check.MC_CHECK_DIR
    s = mc_check.write(out, rows, modes, Fs, Ts, args.samples, joint, args.seed, design)
    print(f"mc-check: {out / 'mc_check.md'}, {out / 'mc_check.csv'} and {out / 'mc_check.png'}")
    for m in modes:
        print(
            f"  {m}: the first-order level over-confident at {s['over_confident'][m]} of "
            f"{s['points']} points"
        )
    if design is not None:
        for m in modes:
            d = design[m]
            print(
                f"  design point, {m}: P(success) {d['p_mc']:.3f} [{d['ci_low']:.3f}, "
                f"{d['ci_high']:.3f}]; failures: {_cause_counts_text(d['failures'], None)}"
                + "".join(f"; {c} from {b}" for c, b in d["bands"].items() if b)
            )
    return EXIT_OK


def _paper_check(result, paper, out_dir: Path, as_json: bool) -> int:
    from .robustness.paper_check import as_dicts, text_table, write_check

    if paper is None:
        raise ConfigError("the store has no runs at the design point (0.7, 1.0): run the grid")
    statements = write_check(result, paper, out_dir)
    if as_json:
        print(json.dumps(as_dicts(statements), indent=2))
    else:
        print(text_table(statements))
        print(f"wrote {out_dir / 'paper_check.json'} and {out_dir / 'paper_check.png'}")
    return EXIT_OK


def _stored_scenario(args: argparse.Namespace, action: str, find) -> int:
    """``grid scenario DIR`` / ``montecarlo scenario DIR``: the scenario YAML of the stored run
    ``find(store)`` picks, printed or written (``--write``, atomically)."""
    from .robustness.repro import scenario_yaml
    from .robustness.store import Store

    if not args.dir:
        raise ConfigError(f"{action} scenario needs the store directory: {action} scenario DIR")
    if args.config or args.scenario or args.overrides or args.preset:
        raise ConfigError(
            f"{action} scenario writes a stored run as it ran: no --preset/--config/--set"
        )
    if args.write:
        check_output_file(args.write, "--write", parents=True)  # made as it is written
    store = Store.open_existing(args.dir)
    rec = find(store)
    text = scenario_yaml(store, rec)
    if args.write:
        from .fileio import atomic_write_text

        atomic_write_text(args.write, text)
        print(f"wrote {args.write}: run '{rec.run_key}' ({rec.status})")
    else:
        sys.stdout.write(text)
    return EXIT_OK


def _grid_scenario(args: argparse.Namespace) -> int:
    from .robustness.repro import find_grid_run, parse_dispersion
    from .robustness.runner import parse_range

    def find(store):
        F, T = parse_range(args.F_range, "--F"), parse_range(args.T_SR_range, "--t-sr")
        if len(F) != 1 or len(T) != 1:  # the defaults are whole axes
            raise ConfigError("grid scenario needs one design point: --F VALUE --t-sr VALUE")
        name, side = parse_dispersion(args.dispersion, store)
        return find_grid_run(store, float(F[0]), float(T[0]), name, side)

    return _stored_scenario(args, "grid", find)


def _mc_scenario(args: argparse.Namespace) -> int:
    from .robustness.repro import find_mc_run

    if args.sample is None or args.sample < 0:
        raise ConfigError("montecarlo scenario needs --sample K (an integer >= 0)")
    return _stored_scenario(
        args,
        "montecarlo",
        lambda store: find_mc_run(
            store, args.sample, args.F, args.T_SR, args.dispersion, args.seed
        ),
    )


def cmd_montecarlo(args: argparse.Namespace) -> int:
    from .robustness.analysis import MAX_SAMPLES, mc_jobs, mc_summary, point_sigma
    from .robustness.runner import execute, sensitivity_jobs
    from .robustness.store import Store
    from .simulation import with_design

    if args.action == "scenario":
        return _mc_scenario(args)
    if args.dir:
        raise ConfigError(
            f"unexpected argument '{args.dir}' (did you mean 'montecarlo scenario {args.dir}'?)"
        )
    for flag, value in (("--sample", args.sample), ("--dispersion", args.dispersion)):
        if value is not None:
            raise ConfigError(f"{flag} applies to 'montecarlo scenario DIR' only")
    if args.samples is None:
        raise ConfigError("montecarlo needs --samples N")
    args.F = 0.7 if args.F is None else args.F
    args.T_SR = 1.0 if args.T_SR is None else args.T_SR
    args.seed = 1 if args.seed is None else args.seed
    if not 1 <= args.samples <= MAX_SAMPLES:
        raise ConfigError(
            f"--samples must lie in [1, {MAX_SAMPLES}] (the 95 % interval of P(success) is "
            f"+-0.0044 at {MAX_SAMPLES}; every sample is held in memory), got {args.samples}"
        )
    if args.seed < 0:
        raise ConfigError(f"--seed must be an integer >= 0, got {args.seed}")
    cfg, _ = _load(args)
    cfg = with_design(cfg, args.F, args.T_SR)
    client = _prepare_run(args, cfg)
    store = Store(args.out, cfg)
    sens = sensitivity_jobs(cfg, args.F, args.T_SR)
    mc = mc_jobs(cfg, args.F, args.T_SR, args.samples, args.joint, args.seed)
    execute(cfg, sens + mc, store, args.workers, client, label="montecarlo")
    by_key = {r.run_key: r for r in store.records()}
    ps = point_sigma(cfg, args.F, args.T_SR, by_key)
    recs = [by_key[j.run_key] for j in mc]
    if args.joint:
        out = mc_summary(recs, ps.n_combined, cfg)
        out.update({"mode": "joint", "n_sigma_kind": "n_combined"})
    else:
        per = {}
        for name, _ in cfg.dispersions.items():
            per[name] = mc_summary([r for r in recs if r.dispersion == name], ps.n_min[name], cfg)
        worst_d = min(per, key=lambda d: per[d]["p_success"])
        out = dict(per[worst_d])
        out.update(
            {
                "mode": "one-at-a-time",
                "dispersion": worst_d,
                "n_sigma_kind": "n_min",
                "per_dispersion": per,
            }
        )
    out.update({"F": args.F, "T_SR": args.T_SR, "seed": args.seed, "store": str(store.path)})
    if args.json:
        print(json.dumps(out, indent=2, default=_json_default))
    else:
        print(
            f"F={args.F:g} T_SR={args.T_SR:g} s, {out['mode']}"
            + (f" (worst: {out['dispersion']})" if not args.joint else "")
            + f": P(success) = {out['p_success']:.4f} [{out['ci_low']:.4f}, {out['ci_high']:.4f}] "
            f"from {out['samples']} samples; sigma level {out['n_sigma']:.2f} implies "
            f"{out['p_sigma']:.4f}; failures: "
            + _cause_counts_text(out["failure_causes"], out["failure_bands"])
        )
    return EXIT_OK


def cmd_presets(args: argparse.Namespace) -> int:
    found = presets()
    if args.name:
        if args.name not in found:
            raise ConfigError(
                f"presets: no preset named '{args.name}' (presets: {', '.join(found) or 'none'})"
            )
        sys.stdout.write(found[args.name].read_text(encoding="utf-8"))
        return EXIT_OK
    rows = [{"name": n, "summary": preset_summary(n), "file": str(p)} for n, p in found.items()]
    if args.json:
        print(json.dumps(rows, indent=2))
        return EXIT_OK
    for r in rows:
        print(f"{r['name']}: {r['summary']}\n  --preset {r['name']}  (or --config {r['file']})")
    return EXIT_OK


def _cause_counts_text(counts: dict[str, int], bands: dict | None = None) -> str:
    """'12 contact (pitch 8.7 to 15.6 deg), 1 held by the air (...)': the causes with failures,
    each with the band of the input it comes from (analysis.failure_bands), or 'none'."""
    from .robustness.analysis import band_text

    def one(c: str, n: int) -> str:
        where = band_text(bands or {}, c)
        return f"{n} {c}" + (f" ({where})" if where else "")

    return ", ".join(one(c, n) for c, n in counts.items() if n) or "none"


def _json_default(x: Any) -> Any:
    return str(x)


COMMANDS = {
    "simulate": cmd_simulate,
    "trim": cmd_trim,
    "grid": cmd_grid,
    "montecarlo": cmd_montecarlo,
    "presets": cmd_presets,
}


# errno values of a write the machine refused (reported as such, exit 1, not an internal error)
WRITE_ERRNOS = frozenset(
    getattr(errno, n)
    for n in ("ENOSPC", "EDQUOT", "EFBIG", "EROFS", "EIO", "EACCES", "EPERM")
    if hasattr(errno, n)
)


def main(argv: list[str] | None = None) -> int:
    from .robustness.runner import FlightSoftwareError

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        with interrupt_on_signals():
            code = COMMANDS[args.command](args)
            sys.stdout.flush()  # a closed pipe is found here, not after the command returned
            return code
    except BrokenPipeError:  # the reader went away (`... | head -1`): as a shell tool, quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # the interpreter's last flush finds nothing
        return 128 + signal.SIGPIPE
    except ConfigError as exc:
        print(f"mars-deploy: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except (SequencerError, FlightSoftwareError) as exc:  # the run, not the input
        print(f"mars-deploy: error: {exc}", file=sys.stderr)
        return EXIT_NOT_MET
    except OSError as exc:
        if exc.errno not in WRITE_ERRNOS:
            print(f"mars-deploy: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
            return EXIT_INTERNAL
        # the machine refused a write (a full disk, a quota, a read-only file system): not a bug
        where = f" '{exc.filename}'" if exc.filename else ""
        print(f"mars-deploy: error: cannot write{where}: {exc.strerror}", file=sys.stderr)
        return EXIT_NOT_MET
    except KeyboardInterrupt as exc:
        name = signal.Signals(getattr(exc, "signum", signal.SIGINT)).name
        print(f"mars-deploy: interrupted ({name})", file=sys.stderr)
        return exit_code_of(exc)
    except Exception as exc:  # an internal error: say so, exit 1
        print(f"mars-deploy: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    raise SystemExit(main())
