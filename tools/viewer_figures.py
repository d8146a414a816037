"""The docs' pictures of the real Rerun web viewer, from a fresh run.

Simulates the design point (F = 0.7, T_SR = 1.0 s; or ``--set`` overrides), saves it with
``mars-deploy view --save``, serves it with ``view --serve`` (loopback) and photographs the page in
headless Chromium (``marsdeploy_tools.webshot``) with the time cursor moved to ``--at`` s of
sim time, where the right wing is on its way. Refuses to write a picture that did not render.

    python tools/viewer_figures.py [--at 1.3] [--out docs/figures/viewer_deployment.png]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

from marsdeploy_tools.webshot import Served, rendered, screenshot  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--at", type=float, default=1.3, help="time cursor, s of sim time")
    ap.add_argument("--out", default=str(ROOT / "docs" / "figures" / "viewer_deployment.png"))
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    args = ap.parse_args(argv)
    if not args.at >= 0.0:
        print(f"error: --at must be >= 0 s, got {args.at}", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as d:
        view = ["--F", "0.7", "--t-sr", "1.0", "--save", str(Path(d) / "v.rrd")]
        for o in args.overrides:
            view += ["--set", o]
        png = Path(d) / "view.png"
        with Served(view) as srv:
            print(f"photographing {srv.url}", flush=True)
            a = screenshot(srv.url, png, timeout=240, at_s=args.at)
        if not rendered(a):
            print(f"error: the viewer did not render: {a}", file=sys.stderr)
            return 1
        Path(args.out).write_bytes(png.read_bytes())
    print(f"wrote {args.out}: aircraft covers {a['aircraft_share']:.0%} of the 3-D view")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
