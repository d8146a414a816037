"""The viewer as a person sees it: the saved recording in the real Rerun web viewer, rendered by
headless Chromium (Playwright, SwiftShader), and the addresses the viewers listen on.

Without Chromium the browser test skips with a loud reason (``apt-get install chromium``);
``make test`` installs it and sets MARSDEPLOY_REQUIRE_ALL=1, so in CI it runs.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import pytest
from conftest import REQUIRE_ALL, require

require("rerun")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
from marsdeploy_tools import viewer  # noqa: E402
from marsdeploy_tools.webshot import (  # noqa: E402
    Served,
    analyse,
    browser,
    content_bottom,
    panels,
    plot_drawn,
    screenshot,
)

AIRCRAFT_SHARE_MIN = 0.08  # the aircraft's bounding box covers at least 8 % of the first 3-D view
# (the whole-trail framing the blueprint replaced gave about 1 %)


def _listening(port: int) -> list[str]:
    """Local addresses of the TCP sockets listening on ``port`` (IPv4 and IPv6)."""
    out = []
    for table, width in (("/proc/net/tcp", 8), ("/proc/net/tcp6", 32)):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            addr, p = local.split(":")
            if state == "0A" and int(p, 16) == port:  # 0A: LISTEN
                if width == 8:
                    b = bytes.fromhex(addr)[::-1]
                    out.append(".".join(str(x) for x in b))
                else:
                    out.append("::" if int(addr, 16) == 0 else addr)
    return out


@pytest.mark.parametrize(("bind", "expected"), [(None, "127.0.0.1"), ("0.0.0.0", "0.0.0.0")])
def test_served_viewer_listens_where_told(bind, expected, tmp_path):
    """``view --serve`` binds loopback unless ``--bind`` says otherwise (both ports)."""
    with Served(["--save", str(tmp_path / "v.rrd")], bind=bind) as srv:
        for port in (srv.web_port, srv.grpc_port):
            assert _listening(port) == [expected], port
        assert srv.url.startswith(f"http://127.0.0.1:{srv.web_port}?url=rerun%2Bhttp")
    assert (tmp_path / "v.rrd").stat().st_size > 0


def test_spawned_viewer_binds_loopback():
    """``view --spawn`` starts the native viewer with ``--bind 127.0.0.1`` by default (the native
    viewer needs a display, so its command is checked, not run)."""
    argv = viewer.viewer_command("spawn", viewer.BIND, 9876, 9090)
    assert argv[1:] == ["--bind", "127.0.0.1", "--port", "9876"]
    serve = viewer.viewer_command("serve", "10.0.0.5", 9876, 9090, "x.rrd")
    assert serve[1:3] == ["--bind", "10.0.0.5"] and "--serve-web" in serve


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--serve", "--bind", "localhost"], "--bind must be an IP address"),
        (["--serve", "--web-port", "0"], "--web-port"),
        (["--save", "x.rrd", "--trail", "0"], "--trail"),
        (["--save", "x.rrd", "--connect", "rerun+http://127.0.0.1:1/proxy"], "pick one"),
    ],
)
def test_view_options_bad_input(args, needle, capsys, tmp_path, monkeypatch):
    from sim_core.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(["view", *args]) == 2
    assert needle in capsys.readouterr().err
    assert not list(tmp_path.iterdir())  # nothing half written


def test_design_point_in_the_real_web_viewer(tmp_path):
    """The design point's recording, opened in the Rerun web viewer in Chromium: the first 3-D
    view frames the aircraft (its bounding box covers a stated share of the view, near its
    middle), the body-frame view is drawn, every plot has its limit lines and curves."""
    if browser() is None:
        msg = "NO BROWSER: chromium is not installed (apt-get install chromium); not checked"
        warnings.warn(msg, stacklevel=1)
        if REQUIRE_ALL:
            pytest.fail(msg)
        pytest.skip(msg)
    require("playwright")
    png = tmp_path / "view.png"
    with Served(["--save", str(tmp_path / "v.rrd")]) as srv:
        a = screenshot(srv.url, png, timeout=240, progress=lambda s: print(s, flush=True))
    assert a == analyse(png)
    assert a["aircraft_share"] >= AIRCRAFT_SHARE_MIN, a
    cx, cy = a["aircraft_centre"]
    assert 0.2 < cx < 0.8 and 0.15 < cy < 0.85, a
    assert a["body_drawn"] > 0.02, a
    for name, v in a["plots"].items():
        assert plot_drawn(v), (name, v)
    assert set(panels()) == {"aircraft", "body", *a["plots"]}


def test_picture_analysis_tells_a_framed_aircraft_from_a_speck(tmp_path):
    """The analysis on drawn pictures: a framed aircraft passes, the old whole-trail framing
    (the aircraft a speck beside a 200 m line) and a blank plot fail."""
    import numpy as np
    from PIL import Image

    w, h = 1600, 900
    img = np.full((h, w, 3), 255, np.uint8)
    img[750] = 223  # the time panel's top border, across the whole width
    p = panels((w, h), 750)
    v = p["aircraft"]
    for name in ("load factor", "hinge moment", "bending", "deployment angle"):
        b = p[name]
        img[b.y0 + 4, b.x0 : b.x1] = (220, 40, 40)  # a limit line
        img[(b.y0 + b.y1) // 2, b.x0 : b.x1] = (80, 80, 220)  # a curve
    framed = img.copy()
    cx, cy = (v.x0 + v.x1) // 2, (v.y0 + v.y1) // 2
    framed[cy - 80 : cy + 80, cx - 120 : cx + 120] = (70, 140, 230)
    speck = img.copy()
    speck[v.y0 : v.y1, v.x1 - 60] = (200, 200, 200)  # the trail: a thin line
    speck[cy : cy + 6, v.x1 - 64 : v.x1 - 56] = (70, 140, 230)
    blank = framed.copy()
    b = p["bending"]
    blank[b.y0 : b.y1, b.x0 : b.x1] = 255
    results = {}
    for name, pic in (("framed", framed), ("speck", speck), ("blank", blank)):
        Image.fromarray(pic).save(tmp_path / f"{name}.png")
        assert content_bottom(pic) == 750
        results[name] = analyse(tmp_path / f"{name}.png")
    assert results["framed"]["aircraft_share"] >= AIRCRAFT_SHARE_MIN
    assert results["speck"]["aircraft_share"] < AIRCRAFT_SHARE_MIN
    assert all(plot_drawn(x) for x in results["framed"]["plots"].values())
    assert not plot_drawn(results["blank"]["plots"]["bending"])
