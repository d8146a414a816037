"""``mars-deploy view``: a deployment (or a whole grid) in Rerun.

Sources: a fresh simulation (``--F --t-sr --set``), a ``simulate --out`` directory (``--run``), an
MCAP recording (``--mcap``) or a grid store (``--grid``). Sinks: ``--save FILE.rrd`` (headless),
``--spawn`` (a viewer), ``--connect ADDR`` (a running viewer).

A deployment: the five plates as boxes of their real size and pose over sim time, the centre
body's trajectory, the gust and air-velocity arrows, the hinge lines; time series of load factor,
hinge moments, bending and deployment angles with the Table 2 limits; release, lock, contact and
limit-violation events on the timeline; a blueprint laying it out. Two 3-D scenes: ``world`` in the
frame ``--frame`` picks (``follow``: origin on A's CG, inertial axes, so the 200 m fall does not run
out of view; ``inertial``; or ``body``) and ``body`` (fixed to A: the wings' motion relative to the
fuselage). The blueprint's first view frames the aircraft (its camera tracks A at a stated
distance), the trail is the last ``--trail`` seconds, plate labels are off, the time panel is
paused with the cursor at the start (the first release at the defaults: Rerun's blueprint has no
setting for the cursor's time).

Viewers started here listen on 127.0.0.1 unless ``--bind`` says otherwise: ``--spawn`` starts the
native viewer (``rerun --bind``), ``--serve`` the web viewer (``rerun --serve-web --bind``).

Exit codes: 0 done; 1 the data did not reach a viewer (``--connect``: nothing listens at the
address; ``--spawn``: no viewer started), or an internal error; 2 bad input (naming the option,
before any work; nothing written); 4 ``--mcap`` of a damaged recording or of a run that did not
finish (marsdeploy_tools.recording's rule: viewed from what the file holds, after saying what is
missing); 130 interrupted (Ctrl-C, SIGTERM, SIGHUP; they are how ``--serve`` is stopped, exit
0). ``--save`` writes a temporary file beside FILE and renames it at the end: however the command
ends otherwise, the temporary file is removed and FILE is left as it was.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

from sim_core.config import PRESET_HELP, add_layer_args
from sim_core.interface.mcap_writer import RecordingError
from sim_core.interface.messages import (
    BODY_COLOURS,
    HINGE_COLOUR,
    HINGE_DRAWN_M,
    quat_to_matrix,
)
from sim_core.interface.names import (
    BODY_NAMES,
    FAILURE,
    FINISHED,
    LIMIT_VIOLATED,
    MARGIN_NAMES,
    RUN_ENDING,
    STARTED,
)

FRAMES = ("follow", "body", "inertial")
BODY = BODY_NAMES
# each body's colour and the hinges', as 8-bit RGB: the markers' colours (one definition)
COLOURS = {b: tuple(round(255 * c) for c in rgba[:3]) for b, rgba in BODY_COLOURS.items()}
HINGE_RGB = tuple(round(255 * c) for c in HINGE_COLOUR[:3])
FLUSH_TIMEOUT_S = 120.0  # s a connected viewer may take to receive a whole recording (a grid
# with every point's trajectories is tens of MB); an address where nothing listens fails after
# the Rerun SDK's own connect timeout (5 s in 0.41), not this
TRAIL_S = 0.3  # s of A's path drawn behind it (about 20 m at 65 m/s): enough to show the
# direction of flight without zooming the view out to the whole fall
SPAWN_ALIVE_S = 1.0  # s a spawned native viewer must stay up after taking the data: without a
# display it opens its gRPC port and then dies a few ms later (winit finds no display), so
# "listening" alone does not show that a window exists
BIND = "127.0.0.1"  # viewers listen on loopback only unless --bind says otherwise
# The cameras, in metres in each scene's axes, looking at A's CG. "world" (follow / inertial:
# X0 down, Y0 east, Z0 south): from above, behind and to the right of the falling aircraft, close
# enough (about 3 m) that the 2.4 m span and the 1 m fuselage fill most of the view. "body"
# (A's FRD axes): from ahead, slightly right and above, so both deployment angles read directly.
EYE_WORLD = {"position": (-1.4, 1.7, 2.0), "eye_up": (-1.0, 0.0, 0.0)}
EYE_BODY = {"position": (2.8, 1.1, -1.3), "eye_up": (0.0, 0.0, -1.0)}


# ---- data ------------------------------------------------------------------------------------
class ViewedRun:
    """One deployment loaded for viewing (a fresh simulation, a ``simulate --out`` directory or a
    recording): columns with simulate's time-series names, the config, and the events."""

    def __init__(
        self, cols: dict, config, events: list[dict], label: str, losses: list[str] | None = None
    ):
        self.cols = {k: np.asarray(v, dtype=float) for k, v in cols.items()}
        self.config = config
        self.events = events
        self.label = label
        self.losses = losses or []  # what a damaged or unfinished recording lacks

    @property
    def t(self) -> np.ndarray:
        return self.cols["t"]


def from_simulation(cfg, F=None, T_SR=None, dt: float | None = None) -> ViewedRun:
    from sim_core.simulation import simulate

    r = simulate(cfg, F, T_SR)
    cols = r.timeseries(dt)
    ev = [{"t": e.t, "kind": e.kind, "wing": e.wing, "detail": e.detail} for e in r.events]
    d = r.config.deployment
    return ViewedRun(cols, r.config, ev, f"F={d.F:g} T_SR={d.T_SR:g}")


def from_run_dir(path: str | Path) -> ViewedRun:
    from sim_core.config import ConfigError, from_dict

    p = Path(path)
    try:
        summary = json.loads((p / "summary.json").read_text())
        with open(p / "timeseries.csv") as fh:
            rows = list(csv.reader(fh))
    except (OSError, ValueError) as exc:
        raise ConfigError(f"--run: '{path}' is not a simulate --out directory ({exc})") from None
    header = rows[0]
    data = np.array(rows[1:], dtype=float)
    cols = {h: data[:, i] for i, h in enumerate(header)}
    cfg = from_dict(summary["config"])
    return ViewedRun(cols, cfg, summary.get("events", []), f"{p.name}")


def from_mcap(path: str | Path) -> ViewedRun:
    from sim_core.config import ConfigError, from_dict, load_config

    from .recording import read_recording, timeseries_columns

    try:
        rec = read_recording(path)
    except RecordingError as exc:
        raise ConfigError(f"--mcap: {exc}") from None
    for line in rec.losses():
        print(f"warning: {line}; viewing what it holds", file=sys.stderr)
    cols = timeseries_columns(rec)
    if not len(cols.get("t", [])):
        raise ConfigError(f"--mcap: '{path}' holds no aircraft states to view")
    started = rec.event(STARTED)
    cfg = from_dict(started["config"]) if started and started.get("config") else load_config()
    events = [e for e in rec.events() if e.get("kind") not in (STARTED, FINISHED)]
    return ViewedRun(cols, cfg, events, Path(path).stem, rec.losses())


# ---- geometry ----------------------------------------------------------------------------------
def plates(cfg) -> tuple[dict[str, list[dict]], list[tuple[np.ndarray, np.ndarray]]]:
    """Each body's plates in Rerun's form (sim_core.geometry.plate_boxes, the one definition):
    centre and half sizes in its own frame (m), rotation as (x, y, z, w); and the hinge axes
    (point, unit direction) in A's frame."""
    from sim_core.geometry import hinge_lines, plate_boxes
    from sim_core.model import build_model

    m = build_model(cfg)
    out: dict[str, list[dict]] = {b: [] for b in BODY}
    for p in plate_boxes(m):
        w, x, y, z = p.orientation
        out[p.body].append(
            {
                "name": p.name,
                "center": list(p.center),
                "half_size": [s / 2 for s in p.size],
                "quat": (x, y, z, w),
            }
        )
    hinges = [(np.array(h.point), np.array(h.axis)) for h in hinge_lines(m)]
    return out, hinges


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a.T
    w2, x2, y2, z2 = b.T
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        -1,
    )


def poses(dep: ViewedRun, frame: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per body: translations (n, 3) and quaternions (n, 4; w, x, y, z) in the chosen frame."""
    c = dep.cols
    p = {b: np.column_stack([c[f"{b}_px"], c[f"{b}_py"], c[f"{b}_pz"]]) for b in BODY}
    q = {b: np.column_stack([c[f"{b}_qw"], c[f"{b}_qx"], c[f"{b}_qy"], c[f"{b}_qz"]]) for b in BODY}
    if frame == "inertial":
        return {b: (p[b], q[b]) for b in BODY}
    if frame == "follow":
        return {b: (p[b] - p["A"], q[b]) for b in BODY}
    RA = quat_to_matrix(q["A"])
    qa_inv = q["A"] * np.array([1, -1, -1, -1])
    return {b: (np.einsum("nji,nj->ni", RA, p[b] - p["A"]), _qmul(qa_inv, q[b])) for b in BODY}


# ---- logging -------------------------------------------------------------------------------------
def _log_scene(dep: ViewedRun, frame: str, root: str, trail_s: float, rec) -> None:
    """The aircraft in ``frame`` under entity ``root``: each body's pose over sim time with its
    plates (static, in its own frame), the hinge lines, the recent trail, gust and air arrows."""
    import rerun as rr

    shapes, hinges = plates(dep.config)
    P = poses(dep, frame)
    t = dep.t
    n = len(t)
    times = [rr.TimeColumn("sim_time", duration=t)]
    w = root
    # body frame: X forward, Y right, Z down; inertial axes: X0 down, Y0 east (right when facing
    # north), Z0 south (back)
    rr.log(
        w,
        rr.ViewCoordinates.FRD if frame == "body" else rr.ViewCoordinates.DRB,
        static=True,
        recording=rec,
    )
    for b in BODY:
        trans, quat = P[b]
        rr.send_columns(
            f"{w}/{b}",
            indexes=times,
            columns=rr.Transform3D.columns(translation=trans, quaternion=quat[:, [1, 2, 3, 0]]),
            recording=rec,
        )
        boxes = shapes[b]
        rr.log(
            f"{w}/{b}/plates",
            rr.Boxes3D(
                centers=[s["center"] for s in boxes],
                half_sizes=[s["half_size"] for s in boxes],
                quaternions=[rr.Quaternion(xyzw=s["quat"]) for s in boxes],
                colors=[COLOURS[b]] * len(boxes),
                labels=[s["name"] for s in boxes],
                show_labels=False,  # the names are in the selection panel; on, they clutter
                fill_mode="solid",
            ),
            static=True,
            recording=rec,
        )
    strips = []
    for point, axis in hinges:
        strips.append([(point + d * axis).tolist() for d in HINGE_DRAWN_M])
    rr.log(
        f"{w}/A/hinge_lines",
        rr.LineStrips3D(
            strips,
            colors=[HINGE_RGB],
            radii=0.005,
            labels=["right hinge", "left hinge"],
            show_labels=False,
        ),
        static=True,
        recording=rec,
    )
    # the last trail_s of A's path (every 10th sample), gust and air velocity at A
    tA = P["A"][0]
    if frame != "body":
        pA = np.column_stack([dep.cols["A_px"], dep.cols["A_py"], dep.cols["A_pz"]])
        first = np.searchsorted(t, t - trail_s)  # the trail's first sample at each sample
        for k in range(0, n, 10):
            rr.set_time("sim_time", duration=float(t[k]), recording=rec)
            path = tA[first[k] : k + 1] if frame == "inertial" else pA[first[k] : k + 1] - pA[k]
            rr.log(
                f"{w}/trajectory",
                rr.LineStrips3D([path], colors=[(200, 200, 200)]),
                recording=rec,
            )
    wind = np.array([0.0, -dep.config.gust.speed_mps, 0.0])
    vA = np.column_stack([dep.cols["A_vx"], dep.cols["A_vy"], dep.cols["A_vz"]])
    air = wind[None, :] - vA  # the air's velocity seen by A (inertial axes)
    gust = np.repeat(wind[None, :], n, axis=0)
    if frame == "body":  # into A's axes
        RA = quat_to_matrix(np.column_stack([dep.cols[f"A_q{k}"] for k in "wxyz"]))
        air = np.einsum("nji,nj->ni", RA, air)
        gust = np.einsum("nji,nj->ni", RA, gust)
    scale = 0.02  # m per m/s
    origin = tA if frame != "body" else np.zeros((n, 3))
    for name, vec, colour in (("gust", gust, (80, 200, 255)), ("air_velocity", air, (255, 90, 90))):
        rr.send_columns(
            f"{w}/{name}",
            indexes=times,
            columns=[
                *rr.Arrows3D.columns(origins=origin, vectors=vec * scale),
            ],
            recording=rec,
        )
        rr.log(
            f"{w}/{name}",
            rr.Arrows3D.from_fields(colors=[colour], labels=[name], show_labels=False),
            static=True,
            recording=rec,
        )


def log_deployment(
    dep: ViewedRun,
    frame: str = "follow",
    prefix: str = "",
    rec=None,
    trail_s: float = TRAIL_S,
) -> None:
    """Log one deployment under ``prefix``: the 3-D scenes ``world`` (in ``frame``) and ``body``
    (fixed to A), the plots and the events."""
    import rerun as rr

    from sim_core.evaluation import hinge_moment, limit_bounds

    t = dep.t
    n = len(t)
    times = [rr.TimeColumn("sim_time", duration=t)]
    _log_scene(dep, frame, f"{prefix}world", trail_s, rec)
    _log_scene(dep, "body", f"{prefix}body", trail_s, rec)
    # time series with the limits
    lim = dep.config.limits
    c = dep.cols
    series = {
        "load_factor": {"load factor": c["load_factor"]},
        "hinge_moment": {"M_hinge_B (right)": c["M_hinge_B"], "-M_hinge_C (left)": -c["M_hinge_C"]},
        "bending": {"M_b/2": c["M_bending"]},
        "deployment_angle": {"theta_B (right)": c["theta_B"], "theta_C (left)": c["theta_C"]},
    }
    bounds = limit_bounds(lim)
    units = {"load_factor": "", "hinge_moment": " N m", "wing_bending": " N m"}
    limits = {  # plot group -> {label: value}, the labels read from the configuration
        group: {
            f"{side} {v:g}{units[item]}": v
            for side, v in zip(("min", "max"), bounds[item], strict=True)
            if v is not None
        }
        for group, item in (
            ("load_factor", "load_factor"),
            ("hinge_moment", "hinge_moment"),
            ("bending", "wing_bending"),
        )
    }
    limits["deployment_angle"] = {"deployed 180 deg": 180.0}
    p = f"{prefix}plots"
    for group, lines in series.items():
        for name, v in lines.items():
            path = f"{p}/{group}/{_slug(name)}"
            rr.log(path, rr.SeriesLines(names=name, widths=2.0), static=True, recording=rec)
            rr.send_columns(
                path, indexes=times, columns=rr.Scalars.columns(scalars=v), recording=rec
            )
        # limit lines wider than the curves: a latched wing's angle lies on the 180 deg line,
        # which stays visible around it
        for name, value in limits[group].items():
            path = f"{p}/{group}/limit_{_slug(name)}"
            rr.log(
                path,
                rr.SeriesLines(names=f"limit {name}", colors=[(220, 40, 40)], widths=4.0),
                static=True,
                recording=rec,
            )
            rr.send_columns(
                path,
                indexes=[rr.TimeColumn("sim_time", duration=[t[0], t[-1]])],
                columns=rr.Scalars.columns(scalars=[value, value]),
                recording=rec,
            )
    # events: releases, locks, contact, and the first violation of each limit
    evs = list(dep.events)
    values = {
        "load_factor": c["load_factor"],
        "hinge_moment": hinge_moment(c["M_hinge_B"], c["M_hinge_C"]),
        "wing_bending": c["M_bending"],
    }
    for item, (lo, hi) in bounds.items():
        name, v = item.replace("_", " "), values[item]
        bad = np.zeros(n, bool)
        if lo is not None:
            bad |= v < lo
        if hi is not None:
            bad |= v > hi
        if bad.any():
            k = int(np.argmax(bad))
            evs.append({"t": float(t[k]), "kind": LIMIT_VIOLATED, "detail": f"{name} = {v[k]:.3g}"})
    for e in sorted(evs, key=lambda e: e["t"]):
        rr.set_time("sim_time", duration=float(e["t"]), recording=rec)
        text = (
            f"{e['kind']}"
            + (f" {e['wing']} wing" if e.get("wing") else "")
            + (f": {e['detail']}" if e.get("detail") else "")
        )
        level = "ERROR" if e["kind"] in (*RUN_ENDING, LIMIT_VIOLATED) else "INFO"
        rr.log(f"{prefix}events", rr.TextLog(text, level=level), recording=rec)


def _slug(name: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in name).strip("_").lower()


def blueprint(prefix: str = "", frame: str = "follow"):
    """The layout: the aircraft framed by a camera that tracks A, the body-frame scene beside
    it, the events below; the margins' plots with their limits on the right; the time panel on
    sim_time, paused."""
    import rerun.blueprint as rrb

    def camera(eye: dict, track: str | None):
        return rrb.EyeControls3D(
            kind=rrb.Eye3DKind.Orbital,
            look_target=(0.0, 0.0, 0.0),
            tracking_entity=track,
            **eye,
        )

    world = f"/{prefix}world"
    scene = EYE_BODY if frame == "body" else EYE_WORLD
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Horizontal(
                    rrb.Spatial3DView(
                        name=f"aircraft ({frame} frame)",
                        origin=world,
                        eye_controls=camera(scene, f"{world}/A" if frame == "inertial" else None),
                    ),
                    rrb.Spatial3DView(
                        name="body frame (fixed to A)",
                        origin=f"/{prefix}body",
                        eye_controls=camera(EYE_BODY, None),
                    ),
                    column_shares=[3, 2],
                ),
                rrb.TextLogView(name="events", origin=f"/{prefix}events"),
                row_shares=[4, 1],
            ),
            rrb.Vertical(
                *[
                    rrb.TimeSeriesView(name=n, origin=f"/{prefix}plots/{g}")
                    for g, n in (
                        ("load_factor", "load factor"),
                        ("hinge_moment", "hinge reaction moment [N m]"),
                        ("bending", "centre-wing bending [N m]"),
                        ("deployment_angle", "deployment angle [deg]"),
                    )
                ]
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="sim_time", play_state="paused", state="expanded"),
        collapse_panels=True,
    )


# ---- grid ----------------------------------------------------------------------------------------
def log_grid(store_dir: str, rec=None, trajectories: bool = True, stride: int = 4) -> int:
    """The grid's n_min_total, V_contributing and E_contributing maps; the nominal runs' status,
    failure cause and lock slack maps (the report's failure_cause.png and lock_slack.png); and each
    design point's nominal deployment angles (every ``stride``-th 5 ms sample). Returns the point
    count."""
    import rerun as rr

    from sim_core.robustness.analysis import analyse_grid
    from sim_core.robustness.figures import (
        CAUSE_COLOURS,
        SLACK_RANGE_S,
        STATUS_COLOURS,
        cause_map,
        lock_slack_map,
        nominal_status_map,
    )
    from sim_core.robustness.store import Store
    from sim_core.simulation import simulate

    store = Store.open_existing(store_dir)
    cfg = store.cfg
    grid = json.loads(store.meta().get("grid") or "null")
    if grid is None:
        from sim_core.config import ConfigError

        raise ConfigError(f"--grid: store '{store.path}' has no grid run")
    res = analyse_grid(cfg, store.records("sens"), grid["F"], grid["T_SR"])
    pts = [(f, t) for f in res.F for t in res.T_SR]
    xy = np.array([[f, t] for f, t in pts])
    n = np.array([res.points[(float(f), float(t))].n_min_total for f, t in pts], float)
    nc = np.clip(np.nan_to_num(n, neginf=-2, posinf=10), -2, 10)
    colours = [(int(255 * (1 - (v + 2) / 12)), int(255 * (v + 2) / 12), 80) for v in nc]
    rr.log(
        "grid/n_min_total",
        rr.Points2D(xy, colors=colours, radii=0.02, labels=[f"{v:.2f}" for v in n]),
        static=True,
        recording=rec,
    )
    palette = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189)]
    for key, cats in (
        ("V_contributing", [*res.dispersions, FAILURE]),
        ("E_contributing", [*MARGIN_NAMES, FAILURE]),
    ):
        labels = [getattr(res.points[(float(f), float(t))], key) for f, t in pts]
        rr.log(
            f"grid/{key}",
            rr.Points2D(
                xy, colors=[palette[cats.index(x) % 5] for x in labels], radii=0.02, labels=labels
            ),
            static=True,
            recording=rec,
        )
    for key, labels, colours in (
        ("nominal_status", nominal_status_map(res).ravel(), STATUS_COLOURS),
        ("failure_cause", cause_map(res).ravel(), CAUSE_COLOURS),
    ):
        rr.log(
            f"grid/{key}",
            rr.Points2D(xy, colors=[colours[x] for x in labels], radii=0.02, labels=list(labels)),
            static=True,
            recording=rec,
        )
    slack = lock_slack_map(res).ravel()
    lo, hi = np.log10(SLACK_RANGE_S)  # the figure's log colour scale
    shade = (np.log10(np.clip(np.nan_to_num(slack, nan=hi), *SLACK_RANGE_S)) - lo) / (hi - lo)
    rr.log(
        "grid/lock_slack",
        rr.Points2D(
            xy,
            colors=[
                (200, 200, 200) if math.isnan(v) else (int(255 * (1 - x)), int(255 * x), 80)
                for v, x in zip(slack, shade, strict=True)
            ],
            radii=0.02,
            labels=["a wing never locked" if math.isnan(v) else f"{v:.3f} s" for v in slack],
        ),
        static=True,
        recording=rec,
    )
    if trajectories:
        for f, t in pts:
            r = simulate(cfg, float(f), float(t))
            cols = r.timeseries()
            tt = np.asarray(cols["t"])[::stride]
            base = f"grid/trajectories/F_{f:.3f}/T_SR_{t:.3f}"
            for name in ("theta_B", "theta_C"):
                rr.send_columns(
                    f"{base}/{name}",
                    indexes=[rr.TimeColumn("sim_time", duration=tt)],
                    columns=rr.Scalars.columns(scalars=np.asarray(cols[name])[::stride]),
                    recording=rec,
                )
    return len(pts)


# ---- the sub-command -------------------------------------------------------------------------
def register(sub: argparse._SubParsersAction):
    p = sub.add_parser("view", help="view a deployment or a grid in Rerun")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--run", metavar="DIR", help="a simulate --out directory")
    src.add_argument("--mcap", metavar="FILE", help="an MCAP recording")
    src.add_argument("--grid", metavar="DIR", help="a grid store directory")
    add_layer_args(
        p,
        config_help="for a fresh simulation: YAML over the shipped defaults",
        set_help="for a fresh simulation: one config value (repeatable)",
        preset_help=f"for a fresh simulation: {PRESET_HELP}",
    )
    p.add_argument("--F", type=float, help="for a fresh simulation")
    p.add_argument("--t-sr", dest="T_SR", type=float, help="for a fresh simulation")
    p.add_argument("--frame", choices=FRAMES, default="follow", help="3-D frame (default follow)")
    p.add_argument(
        "--trail",
        type=float,
        default=TRAIL_S,
        metavar="S",
        help=f"s of path drawn (default {TRAIL_S})",
    )
    p.add_argument("--no-trajectories", action="store_true", help="grid: maps only")
    p.add_argument("--save", metavar="FILE.rrd", help="write a recording (no viewer needed)")
    out = p.add_mutually_exclusive_group()
    out.add_argument("--spawn", action="store_true", help="open the native Rerun viewer")
    out.add_argument(
        "--serve", action="store_true", help="serve the web viewer until Ctrl-C (prints its URL)"
    )
    out.add_argument("--connect", metavar="ADDR", help="stream to a running viewer (gRPC URL)")
    p.add_argument(
        "--bind", default=BIND, metavar="IP", help=f"address viewers listen on (default {BIND})"
    )
    p.add_argument("--web-port", type=int, default=9090, help="--serve: the page's port")
    p.add_argument("--grpc-port", type=int, default=9876, help="--spawn/--serve: the data port")
    return cmd_view


def rerun_executable() -> str:
    """The rerun CLI of this environment (beside the Python interpreter), else on PATH."""
    import shutil
    import sys

    here = Path(sys.executable).with_name("rerun")
    found = str(here) if here.exists() else shutil.which("rerun")
    if not found:
        from sim_core.config import ConfigError

        raise ConfigError("no 'rerun' executable found (pip install rerun-sdk)")
    return found


def viewer_command(kind: str, bind: str, grpc_port: int, web_port: int, rrd: str = "") -> list:
    """The argv of a viewer: "spawn" (native, listening for data on grpc_port) or "serve" (the
    web viewer on web_port serving ``rrd`` over grpc_port); both bound to ``bind``."""
    argv = [rerun_executable(), "--bind", bind, "--port", str(grpc_port)]
    if kind == "serve":
        argv += ["--serve-web", "--web-viewer-port", str(web_port), rrd]
    return argv


def web_url(bind: str, web_port: int, grpc_port: int) -> str:
    """The web viewer's page for a --serve, as this machine reaches it."""
    from urllib.parse import quote

    host = _local_host(bind)
    data = quote(f"rerun+http://{host}:{grpc_port}/proxy", safe="")
    return f"http://{host}:{web_port}?url={data}"


def _wait_listening(host: str, port: int, proc, timeout: float = 30.0) -> None:
    import socket
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"the viewer exited with {proc.returncode}")
        with socket.socket() as s:
            if s.connect_ex((host, port)) == 0:
                return
        time.sleep(0.1)
    raise RuntimeError(f"the viewer did not listen on {host}:{port} within {timeout:g} s")


def _exited_within(proc, seconds: float) -> bool:
    """Whether ``proc`` ends within ``seconds`` (waits at most that long)."""
    import subprocess

    try:
        proc.wait(timeout=seconds)
    except subprocess.TimeoutExpired:
        return False
    return True


def _no_native_viewer(viewer, why) -> int:
    """Stop what is left of a spawned native viewer and say why it is not there; exit 1."""
    stop_group(viewer)
    print(
        f"error: {why} (the native viewer needs a display; --serve runs the web viewer)",
        file=sys.stderr,
    )
    return 1


def _check_view_args(args: argparse.Namespace) -> None:
    import ipaddress

    import rerun as rr

    from sim_core.config import ConfigError
    from sim_core.fileio import check_output_file

    if not (args.save or args.spawn or args.connect or args.serve):
        raise ConfigError("view needs one of --save FILE.rrd, --spawn, --serve or --connect ADDR")
    if args.save:
        check_output_file(args.save, "--save")
    if args.connect is not None:
        try:
            rr.GrpcSink(args.connect)  # Rerun's own parsing of the address (connects nothing)
        except (RuntimeError, ValueError) as exc:
            raise ConfigError(
                f"--connect: {exc} (a viewer's gRPC address: rerun+http://HOST:PORT/proxy)"
            ) from None
    for other in ("connect", "spawn"):
        if args.save and getattr(args, other):
            raise ConfigError(f"--save and --{other}: pick one (--{other} streams to a viewer)")
    if not (args.trail > 0 and math.isfinite(args.trail)):
        raise ConfigError(f"--trail must be > 0 s, got {args.trail}")
    try:
        ipaddress.IPv4Address(args.bind)
    except ValueError:
        raise ConfigError(f"--bind must be an IPv4 address, got {args.bind!r}") from None
    for name in ("web_port", "grpc_port"):
        if not 1 <= getattr(args, name) <= 65535:
            raise ConfigError(f"--{name.replace('_', '-')} must be in 1..65535")


def _interrupt(*_) -> None:
    raise KeyboardInterrupt


def cmd_view(args: argparse.Namespace) -> int:
    import shutil
    import signal
    import tempfile
    import threading

    _check_view_args(args)
    # SIGTERM and SIGHUP end the command as Ctrl-C does: through every cleanup below
    main_thread = threading.current_thread() is threading.main_thread()
    sigs = (signal.SIGTERM, signal.SIGHUP) if main_thread else ()
    previous = {sig: signal.signal(sig, _interrupt) for sig in sigs}
    scratch = tempfile.mkdtemp(prefix="marsdeploy-view-") if args.serve and not args.save else None
    try:
        return _view(args, args.save or (scratch and str(Path(scratch) / "view.rrd")))
    finally:
        if scratch:  # the file --serve served when no --save kept it
            shutil.rmtree(scratch, ignore_errors=True)
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _view(args: argparse.Namespace, save: str | None) -> int:
    """Log the source to the sink ``save`` (a file), a spawned viewer or ``--connect``; then,
    with ``--serve``, serve the file to the web viewer until stopped."""
    import subprocess

    import rerun as rr

    from sim_core.config import parse_set
    from sim_core.scenario import run_config

    from .recording import EXIT_DAMAGED

    if args.grid:
        source = None
    elif args.run:
        source = from_run_dir(args.run)
    elif args.mcap:
        source = from_mcap(args.mcap)
    else:
        source = from_simulation(
            run_config(preset=args.preset, config=args.config, overrides=parse_set(args.overrides)),
            args.F,
            args.T_SR,
        )
    rr.init("marsdeploy", spawn=False)
    bp = None if args.grid else blueprint(frame=args.frame)
    viewer = None
    tmp = None  # the file being written, until it is renamed to ``save``
    try:
        if save:
            # beside FILE (one file system, so the rename is atomic), this process's own name
            tmp = str(Path(save).with_name(f".{Path(save).name}.{os.getpid()}.tmp"))
            rr.save(tmp, default_blueprint=bp)  # creates the file at once
        elif args.spawn:
            viewer = subprocess.Popen(
                viewer_command("spawn", args.bind, args.grpc_port, args.web_port),
                start_new_session=True,
            )
            try:
                _wait_listening(_local_host(args.bind), args.grpc_port, viewer)
            except RuntimeError as exc:
                return _no_native_viewer(viewer, exc)
            url = f"rerun+http://{_local_host(args.bind)}:{args.grpc_port}/proxy"
            rr.connect_grpc(url, default_blueprint=bp)
        else:
            url = args.connect
            rr.connect_grpc(url, default_blueprint=bp)
        if args.grid:
            n = log_grid(args.grid, trajectories=not args.no_trajectories)
            what = f"grid of {n} design points"
        else:
            log_deployment(source, args.frame, trail_s=args.trail)
            what = f"deployment {source.label} ({len(source.t)} samples, frame {args.frame})"
        if not save:
            # the SDK's answer to whether the data went out: its flush fails when the gRPC
            # connection was never made (or was lost) within its connect timeout
            try:
                rr.get_global_data_recording().flush(timeout_sec=FLUSH_TIMEOUT_S)
            except RuntimeError as exc:
                if viewer is not None and _exited_within(viewer, SPAWN_ALIVE_S):
                    rr.disconnect()
                    return _no_native_viewer(viewer, f"the viewer exited with {viewer.returncode}")
                where = "--connect" if args.connect else "the spawned viewer"
                print(
                    f"error: {where}: nothing listens at {url}, so nothing was sent (Rerun: {exc})",
                    file=sys.stderr,
                )
                rr.disconnect()  # the SDK's last connection attempt (5 s in 0.41)
                return 1
        rr.disconnect()
        if viewer is not None and _exited_within(viewer, SPAWN_ALIVE_S):
            return _no_native_viewer(viewer, f"the viewer exited with {viewer.returncode}")
        if save:
            os.replace(tmp, save)
            tmp = None
            if args.save:
                print(f"wrote {save}: {what}")
        else:
            print(
                f"sent {what}"
                + (f" to the viewer on {args.bind}:{args.grpc_port}" if viewer else f" to {url}")
            )
    finally:
        if tmp is not None:  # an error, an exception or an interruption before the rename
            rr.disconnect()  # closes the file
            Path(tmp).unlink(missing_ok=True)
    code = _serve(args, save) if args.serve else 0
    losses = source.losses if source is not None else []
    if losses and code == 0:
        print(f"mars-deploy view: {'; '.join(losses)}; exit {EXIT_DAMAGED}", file=sys.stderr)
        return EXIT_DAMAGED
    return code


def _local_host(bind: str) -> str:
    """Where this machine reaches a viewer bound to ``bind`` (any address: loopback)."""
    return "127.0.0.1" if bind == "0.0.0.0" else bind


def stop_group(proc) -> None:
    """Stop a viewer and everything in its process group (the ``rerun`` wrapper starts the real
    binary as its child), also when the wrapper has already gone."""
    import os
    import signal
    import subprocess

    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            continue
        if sig == signal.SIGTERM:
            try:  # a child that outlived its wrapper
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            return


def _serve(args: argparse.Namespace, rrd: str) -> int:
    """Run the web viewer on ``rrd`` until Ctrl-C, SIGTERM or SIGHUP; its address is printed
    once both ports listen. Exit 0 when stopped, 1 when the viewer ended by itself."""
    import subprocess

    proc = None  # cmd_view turns SIGTERM and SIGHUP into KeyboardInterrupt
    try:
        proc = subprocess.Popen(
            viewer_command("serve", args.bind, args.grpc_port, args.web_port, rrd),
            start_new_session=True,
            stdout=subprocess.DEVNULL,
        )
        host = _local_host(args.bind)
        _wait_listening(host, args.web_port, proc)
        _wait_listening(host, args.grpc_port, proc)
        print(f"serving {web_url(args.bind, args.web_port, args.grpc_port)}", flush=True)
        print(f"viewer process group {proc.pid}", flush=True)
        code = proc.wait()
        print(f"error: the web viewer exited by itself (code {code})", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 0
    except RuntimeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    finally:
        if proc is not None:
            stop_group(proc)
