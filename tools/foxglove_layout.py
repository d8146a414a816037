"""The Foxglove layout shipped with the ROS package (``marsdeploy_ros/data/foxglove_layout.json``),
generated from the contract and the default configuration so no topic name or limit is typed twice.

Panels: a 3-D view of the aircraft (the ``/aircraft/geometry`` markers placed by ``/tf`` and
``/tf_static``, the camera following A's position with the world frame's axes, Z up), plots of the
three evaluated items with their limits as reference lines (``evaluation.limit_bounds`` of the
default configuration), the latest event and the verdict, and the node logs (``/rosout``, live only:
a recording does not carry it). Layout format: Foxglove's layout JSON (``configById`` of panel ids
``Type!name``, a ``layout`` tree of splits).

    python tools/foxglove_layout.py --write | --check
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from sim_core import load_config
from sim_core.evaluation import limit_bounds
from sim_core.interface import contract as C

ROOT = Path(__file__).resolve().parents[1]
LAYOUT_PATH = ROOT / "ros2_ws/src/marsdeploy_ros/marsdeploy_ros/data/foxglove_layout.json"
TITLE = "foxglovePanelTitle"  # Foxglove's key of a panel's own title
SERIES_COLOUR = "#4e98e2"  # display only: the plotted value
LIMIT_COLOUR = "#e5484d"  # display only: its limits
# the 3-D camera: distance (m) a little over the 2.4 m span of the deployed wings so the whole
# aircraft is in view; phi (deg from straight down) and azimuth: an oblique view from the side
CAMERA = {"perspective": True, "distance": 4.0, "phi": 70.0, "thetaOffset": 90.0}
FRAME_AXIS_SCALE_M = 0.3  # display only: the drawn frame axes, a third of the chord scale


def _load_channel(name: str) -> str:
    """Foxglove message path of one named channel of /truth/loads (JointState: position[i])."""
    return f"{C.LOADS}.position[{C.LOAD_NAMES.index(name)}]"


def _plot(title: str, channel: str, bounds: tuple[float | None, float | None], unit: str) -> dict:
    """A time plot of one loads channel and a reference line per bound (a numeric path is a
    horizontal line in Foxglove's Plot panel)."""
    paths = [
        {
            "value": _load_channel(channel),
            "enabled": True,
            "label": f"{channel} ({unit})" if unit else channel,
            "color": SERIES_COLOUR,
            "timestampMethod": "receiveTime",
        }
    ]
    for which, v in zip(("min", "max"), bounds, strict=True):
        if v is not None:
            paths.append(
                {
                    "value": repr(float(v)),
                    "enabled": True,
                    "label": f"{which} limit {v:g} {unit}".rstrip(),
                    "color": LIMIT_COLOUR,
                    "timestampMethod": "receiveTime",
                }
            )
    return {
        TITLE: title,
        "paths": paths,
        "showXAxisLabels": True,
        "showYAxisLabels": True,
        "showLegend": True,
        "legendDisplay": "floating",
        "showPlotValuesInLegend": True,
        "isSynced": True,
        "xAxisVal": "timestamp",
        "sidebarDimension": 240,
    }


def _raw(title: str, topic: str) -> dict:
    return {
        TITLE: title,
        "topicPath": topic,
        "diffEnabled": False,
        "diffMethod": "custom",
        "diffTopicPath": "",
        "showFullMessageForDiff": False,
    }


def layout() -> dict:
    """The layout of the default configuration's limits and evaluated load factor definition."""
    cfg = load_config()
    b = limit_bounds(cfg.limits)
    lf = cfg.evaluation.load_factor  # the evaluated definition the load_factor channel carries
    config_by_id = {
        "3D!aircraft": {
            TITLE: "aircraft (following A)",
            "followTf": C.BODY_FRAMES[0],
            "followMode": "follow-position",
            "topics": {C.GEOMETRY: {"visible": True}},
            "transforms": {},
            "scene": {"transforms": {"showLabel": True, "axisScale": FRAME_AXIS_SCALE_M}},
            "cameraState": CAMERA,
        },
        "Plot!load_factor": _plot(f"load factor ({lf})", "load_factor", b["load_factor"], ""),
        "Plot!hinge_moment": _plot("hinge moment", "hinge_moment", b["hinge_moment"], "N m"),
        "Plot!wing_bending": _plot(
            "centre-wing bending (Eq. 15)", "M_bending", b["wing_bending"], "N m"
        ),
        "RawMessages!events": _raw("latest event", C.EVENTS),
        "RawMessages!verdict": _raw("verdict", C.VERDICT),
        "RosOut!logs": {TITLE: "node logs (live)", "searchTerms": [], "minLogLevel": 1},
    }
    tree = {
        "direction": "row",
        "first": "3D!aircraft",
        "second": {
            "direction": "column",
            "first": {
                "direction": "column",
                "first": "Plot!load_factor",
                "second": {
                    "direction": "column",
                    "first": "Plot!hinge_moment",
                    "second": "Plot!wing_bending",
                    "splitPercentage": 50,
                },
                "splitPercentage": 33,
            },
            "second": {
                "direction": "row",
                "first": "RawMessages!events",
                "second": {
                    "direction": "column",
                    "first": "RawMessages!verdict",
                    "second": "RosOut!logs",
                    "splitPercentage": 50,
                },
                "splitPercentage": 50,
            },
            "splitPercentage": 70,
        },
        "splitPercentage": 50,
    }
    return {
        "configById": config_by_id,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1.0},
        "layout": tree,
    }


def render() -> str:
    return json.dumps(layout(), indent=2) + "\n"


def referenced_topics(d: dict) -> set[str]:
    """Every topic a layout names: 3-D topics, plot paths (not reference lines), raw messages."""
    out: set[str] = set()
    for cfg in d["configById"].values():
        out |= set(cfg.get("topics", {}))
        if cfg.get("topicPath"):
            out.add(cfg["topicPath"].split(".")[0])
        for p in cfg.get("paths", []):
            if p["value"].startswith("/"):
                out.add(p["value"].split(".")[0])
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", action="store_true", help="write the layout file")
    g.add_argument("--check", action="store_true", help="exit 1 if the file is not up to date")
    args = ap.parse_args(argv)
    text = render()
    if args.write:
        LAYOUT_PATH.write_text(text)
        print(f"wrote {LAYOUT_PATH.relative_to(ROOT)}")
        return 0
    if not LAYOUT_PATH.exists() or LAYOUT_PATH.read_text() != text:
        print(f"{LAYOUT_PATH.relative_to(ROOT)} is stale: python tools/foxglove_layout.py --write")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
