"""The viewer as a person sees it: the saved recording in the real Rerun web viewer, rendered by
headless Chromium (Playwright, SwiftShader), and the addresses the viewers listen on.

Without Chromium the browser test skips with a loud reason (``apt-get install chromium``);
``make test`` installs it and sets MARSDEPLOY_REQUIRE_ALL=1, so in CI it runs.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from conftest import require, require_browser

require("rerun")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
from marsdeploy_tools import viewer  # noqa: E402
from marsdeploy_tools.webshot import (  # noqa: E402
    Served,
    analyse,
    content_bottom,
    panels,
    plot_drawn,
    screenshot,
)

# the wings' bounding box in the first 3-D view, as a share of the view: folded under the fuselage
# at the start, and out at 1.6 s (a framing of the whole trail shows neither wing at all)
SHARE_FOLDED_MIN = 0.03
SHARE_DEPLOYING_MIN = 0.15
SHARE_MAX = 0.9  # not a camera inside a plate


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


def test_spawn_without_a_display_says_so(monkeypatch, capsys):
    """``view --spawn`` really starts the native viewer (bound to loopback); without a display it
    exits 1 with a clear message and leaves no viewer process behind."""
    import subprocess

    from sim_core.cli import main

    for var in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"):
        monkeypatch.delenv(var, raising=False)
    started = []
    real_popen = subprocess.Popen

    def popen(*a, **k):
        started.append(real_popen(*a, **k))
        return started[-1]

    monkeypatch.setattr(subprocess, "Popen", popen)
    assert main(["view", "--spawn", "--grpc-port", "9979"]) == 1
    assert "needs a display" in capsys.readouterr().err
    (viewer,) = started
    assert viewer.args[1:5] == ["--bind", "127.0.0.1", "--port", "9979"]
    assert viewer.poll() is not None


def test_spawned_viewer_that_dies_after_listening_is_reported(monkeypatch, capsys):
    """A native viewer without a display opens its gRPC port and dies a few ms later; which of the
    two the command sees first is a race. A stand-in viewer that listens and then exits makes
    that order certain: the command still says the viewer needs a display and exits 1."""
    import textwrap

    from sim_core.cli import main

    stand_in = textwrap.dedent(
        """
        import socket, sys, time
        s = socket.socket(); s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", int(sys.argv[1]))); s.listen(); time.sleep(0.3); sys.exit(3)
        """
    )
    monkeypatch.setattr(
        viewer,
        "viewer_command",
        lambda kind, bind, port, *_: [sys.executable, "-c", stand_in, str(port)],
    )
    assert main(["view", "--spawn", "--grpc-port", "9981"]) == 1
    err = capsys.readouterr().err
    assert "the viewer exited with 3" in err and "needs a display" in err, err


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--serve", "--bind", "localhost"], "--bind must be an IPv4 address"),
        (["--serve", "--bind", "::1"], "--bind must be an IPv4 address"),
        (["--save", "x.rrd", "--spawn"], "--save and --spawn: pick one"),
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
    view frames the aircraft (both wings seen, their box a stated share of the view near its
    middle, at the start and with the cursor moved to 1.6 s), the body-frame view is drawn,
    every plot has its limit lines and curves."""
    require_browser()
    require("playwright")
    start, later = tmp_path / "start.png", tmp_path / "later.png"
    with Served(["--save", str(tmp_path / "v.rrd")]) as srv:
        screenshot(srv.url, later, timeout=240, at_s=1.6, start_png=start, progress=print)
    for png, share_min in ((start, SHARE_FOLDED_MIN), (later, SHARE_DEPLOYING_MIN)):
        a = analyse(png)
        assert min(a["wing_px"].values()) >= 500, (png.name, a)
        assert share_min <= a["aircraft_share"] <= SHARE_MAX, (png.name, a)
        cx, cy = a["aircraft_centre"]
        assert 0.2 < cx < 0.8 and 0.2 < cy < 0.8, (png.name, a)
        assert a["body_drawn"] > 0.02, (png.name, a)
        for name, v in a["plots"].items():
            assert plot_drawn(v), (png.name, name, v)
    # the cursor moved: the wings are out, so their box grew
    assert analyse(later)["aircraft_share"] > 2 * analyse(start)["aircraft_share"]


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
    framed[cy - 120 : cy + 120, cx - 180 : cx] = (70, 140, 230)  # left wing, blue
    framed[cy - 120 : cy + 120, cx : cx + 180] = (230, 120, 60)  # right wing, orange
    speck = img.copy()
    speck[v.y0 : v.y1, v.x1 - 60] = (200, 200, 200)  # the trail: a thin line
    speck[cy : cy + 3, v.x1 - 64 : v.x1 - 60] = (70, 140, 230)
    speck[cy : cy + 3, v.x1 - 60 : v.x1 - 56] = (230, 120, 60)
    blank = framed.copy()
    b = p["bending"]
    blank[b.y0 : b.y1, b.x0 : b.x1] = 255
    results = {}
    for name, pic in (("framed", framed), ("speck", speck), ("blank", blank)):
        Image.fromarray(pic).save(tmp_path / f"{name}.png")
        assert content_bottom(pic) == 750
        results[name] = analyse(tmp_path / f"{name}.png")
    assert SHARE_DEPLOYING_MIN <= results["framed"]["aircraft_share"] <= SHARE_MAX
    assert results["speck"]["aircraft_share"] < SHARE_FOLDED_MIN
    assert all(plot_drawn(x) for x in results["framed"]["plots"].values())
    assert not plot_drawn(results["blank"]["plots"]["bending"])
