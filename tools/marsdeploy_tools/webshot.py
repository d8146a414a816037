"""Pictures of a deployment in the real Rerun web viewer, and what a picture shows.

``mars-deploy view --serve`` serves a recording to the web viewer; a headless Chromium (Playwright,
software rendering by SwiftShader) opens the page and takes screenshots until the 3-D views and
the plots have rendered. :func:`analyse` then reads the picture: the aircraft's bounding box in
the first 3-D view (pixels that are neither the view's white background nor its light grid) and
the limit lines and curves in each plot panel. The panel rectangles follow from the blueprint's
shares (``viewer.blueprint``) in the fixed viewport :data:`VIEWPORT`, between the viewer's top bar
and the top border of its time panel, found in the picture (the viewer sizes that panel itself).

Used by ``tests/test_webview.py`` (the checks) and ``tools/viewer_figures.py`` (the docs' pictures).
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

VIEWPORT = (1600, 900)  # px, the page size every picture is taken at
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--ignore-gpu-blocklist",
]
CONTENT_TOP = 36  # px: the viewer's top bar ends here (rerun-sdk 0.41)
LEFT_SHARE = 3 / 5  # the 3-D views and events | the plots (viewer.blueprint column_shares)
VIEW3D_SHARE = 3 / 5  # the tracked view | the body-frame view
VIEW3D_ROWS = 4 / 5  # the 3-D views | the events (row_shares 4:1)
PLOTS = ("load factor", "hinge moment", "bending", "deployment angle")
TITLE_PX = 24  # a panel's title bar


def browser() -> str | None:
    """The Chromium executable, or None when none is installed."""
    return shutil.which("chromium") or shutil.which("chromium-browser")


@dataclass
class Box:
    """A rectangle in picture pixels: x0 <= x < x1, y0 <= y < y1."""

    x0: int
    y0: int
    x1: int
    y1: int

    @property
    def area(self) -> int:
        return max(self.x1 - self.x0, 0) * max(self.y1 - self.y0, 0)

    def of(self, img: np.ndarray) -> np.ndarray:
        return img[self.y0 : self.y1, self.x0 : self.x1]


def content_bottom(img: np.ndarray) -> int:
    """The row of the time panel's top border: the first row below the top bar that is one
    non-white colour across the whole width (panels end at the column separators; this line
    does not). The picture's height when there is none."""
    rgb = img[..., :3].astype(int)
    for y in range(CONTENT_TOP + 2 * TITLE_PX, rgb.shape[0]):
        row = rgb[y]
        first = row[0]
        if first.min() < 250 and (np.abs(row - first).max(-1) <= 2).mean() > 0.99:
            return y
    return rgb.shape[0]


def panels(size: tuple[int, int] = VIEWPORT, bottom: int | None = None) -> dict[str, Box]:
    """The blueprint's panels (below their title bars) in a picture of ``size`` whose content
    area ends at row ``bottom`` (the time panel's border, :func:`content_bottom`)."""
    w, h_img = size
    y0, y1 = CONTENT_TOP, h_img if bottom is None else bottom
    left = int(w * LEFT_SHARE)
    view_w = int(left * VIEW3D_SHARE)
    view_y1 = y0 + int((y1 - y0) * VIEW3D_ROWS)
    out = {
        "aircraft": Box(0, y0 + TITLE_PX, view_w, view_y1),
        "body": Box(view_w, y0 + TITLE_PX, left, view_y1),
    }
    h = (y1 - y0) / len(PLOTS)
    for i, name in enumerate(PLOTS):
        # the top limit line is drawn right under the title bar: start a little higher
        out[name] = Box(left, int(y0 + i * h) + TITLE_PX - 6, w, int(y0 + (i + 1) * h))
    return out


def _scene_mask(img: np.ndarray) -> np.ndarray:
    """Pixels of drawn objects in a 3-D view: not the near-white background nor the light grey
    grid (every channel above 200 and nearly equal), i.e. dark or coloured."""
    rgb = img[..., :3].astype(int)
    light_grey = (rgb.min(-1) > 200) & (rgb.max(-1) - rgb.min(-1) < 20)
    return ~light_grey


def _wing_masks(img: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The right wing's orange and the left wing's blue plates (viewer.COLOURS B and C), lit or
    shaded: the hue of each, whatever the brightness."""
    rgb = img[..., :3].astype(int)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    orange = (r > 90) & (r - b > 60) & (r > g + 30) & (g > b)
    blue = (b > 90) & (b - r > 60) & (b > g + 20) & (g > r)
    return orange, blue


def _red(img: np.ndarray) -> np.ndarray:
    """The limit lines' red (220, 40, 40), also where a thin line is blended with the white."""
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return (r > 180) & (r - g > 70) & (r - b > 70) & (abs(g - b) < 30)


def _curves(img: np.ndarray) -> np.ndarray:
    """Saturated, non-red pixels: the plotted series."""
    rgb = img[..., :3].astype(int)
    sat = rgb.max(-1) - rgb.min(-1)
    return (sat > 60) & ~_red(img)


def analyse(png: str | Path) -> dict:
    """What the picture shows: the bounding box of the wings' plates (both must be seen) as a
    share of the first 3-D view and its centre (fractions of the view), the count of each wing's
    pixels, the drawn share of the body view, and per plot the count of limit-line and curve
    pixels."""
    from PIL import Image

    img = np.asarray(Image.open(png).convert("RGB"))
    bottom = content_bottom(img)
    p = panels((img.shape[1], img.shape[0]), bottom)
    out: dict = {"content_bottom": bottom}
    view = p["aircraft"]
    orange, blue = _wing_masks(view.of(img))
    out["wing_px"] = {"right": int(orange.sum()), "left": int(blue.sum())}
    # the aircraft's box: the two wings' pixels and the drawn pixels between them (the centre
    # body), not the trail or the arrows elsewhere in the view
    ys, xs = np.nonzero(orange | blue)
    if min(out["wing_px"].values()) < 50:
        out["aircraft_share"], out["aircraft_centre"] = 0.0, None
    else:
        x0, x1 = np.percentile(xs, [1, 99])  # robust to a stray pixel
        y0, y1 = np.percentile(ys, [1, 99])
        out["aircraft_share"] = float((x1 - x0) * (y1 - y0) / view.area)
        out["aircraft_centre"] = (
            float((x0 + x1) / 2 / (view.x1 - view.x0)),
            float((y0 + y1) / 2 / (view.y1 - view.y0)),
        )
    out["body_drawn"] = float(_scene_mask(p["body"].of(img)).mean())
    out["plots"] = {
        name: {
            "limit_px": int(_red(p[name].of(img)).sum()),
            "curve_px": int(_curves(p[name].of(img)).sum()),
        }
        for name in PLOTS
    }
    return out


def rendered(a: dict) -> bool:
    """The views have drawn: an aircraft in the first view, curves and limits in every plot."""
    return a["aircraft_share"] > 0.01 and all(plot_drawn(v) for v in a["plots"].values())


def plot_drawn(v: dict) -> bool:
    """A plot shows its limit line(s) and its curves: at least half a panel's width of each."""
    return v["limit_px"] > 300 and v["curve_px"] > 300


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Served:
    """``mars-deploy view ARGS --serve`` in a process group of its own: the URL it prints, the
    ports it was given; stopped on exit, with the viewer it started (which ``view`` runs in a
    process group of its own and names on its second line)."""

    def __init__(self, view_args: list[str], bind: str | None = None, timeout: float = 120.0):
        import queue
        import tempfile
        import threading

        self.web_port, self.grpc_port = _free_port(), _free_port()
        cmd = [sys.executable, "-m", "sim_core.cli", "view", *view_args, "--serve"]
        cmd += ["--web-port", str(self.web_port), "--grpc-port", str(self.grpc_port)]
        if bind is not None:
            cmd += ["--bind", bind]
        self.stderr = tempfile.TemporaryFile(mode="w+")  # read only on failure: never fills
        self.proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=self.stderr, text=True, start_new_session=True
        )
        self.url, self.viewer_group = "", None
        lines: queue.Queue = queue.Queue()
        threading.Thread(
            target=lambda: [lines.put(x) for x in self.proc.stdout], daemon=True
        ).start()
        try:
            deadline = time.monotonic() + timeout
            while not (self.url and self.viewer_group) and time.monotonic() < deadline:
                try:
                    line = lines.get(timeout=0.5)
                except queue.Empty:
                    if self.proc.poll() is not None:
                        break
                    continue
                if m := re.match(r"serving (\S+)", line):
                    self.url = m.group(1)
                elif m := re.match(r"viewer process group (\d+)", line):
                    self.viewer_group = int(m.group(1))
            if not (self.url and self.viewer_group):
                self.stderr.seek(0)
                raise RuntimeError(f"view --serve did not start: {self.stderr.read()[-2000:]}")
        except BaseException:
            self.stop()
            raise

    def stop(self) -> None:
        from .viewer import stop_group

        stop_group(self.proc)  # view stops its viewer itself on SIGTERM
        if self.viewer_group:  # whatever is left of the viewer's own group
            try:
                os.killpg(self.viewer_group, signal.SIGKILL)
            except ProcessLookupError:
                pass

    def __enter__(self) -> Served:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


# s one picture may take: SwiftShader draws the viewer on the CPU, and on a loaded two-core
# machine one frame once took longer than Playwright's default 30 s
SHOT_TIMEOUT_S = 120.0


def _shot(page, out: Path, budget_s: float, progress) -> bool:
    """One screenshot of ``page`` into ``out`` within ``min(budget_s, SHOT_TIMEOUT_S)``; False
    (and a progress line) when the browser did not give one in time."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    ms = 1000.0 * max(1.0, min(budget_s, SHOT_TIMEOUT_S))
    try:
        page.screenshot(path=str(out), timeout=ms)
    except PlaywrightTimeout:
        progress(f"  no picture within {ms / 1000:.0f} s (a loaded machine); trying again")
        return False
    return True


def screenshot(
    url: str,
    out: str | Path,
    timeout: float = 180.0,
    at_s: float | None = None,
    progress=print,
    start_png: str | Path | None = None,
) -> dict:
    """Open ``url`` in headless Chromium, screenshot every few seconds until :func:`rendered`
    (or ``timeout`` s), optionally move the time cursor to ``at_s`` (s of sim time, typed into
    the time panel's time field; the picture before that kept as ``start_png`` if given), and
    write the last picture to ``out``. Returns its :func:`analyse`."""
    from playwright.sync_api import sync_playwright

    exe = browser()
    if exe is None:
        raise RuntimeError("no chromium installed (apt-get install chromium)")
    out = Path(out)
    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
        try:
            page = b.new_page(viewport={"width": VIEWPORT[0], "height": VIEWPORT[1]})
            page.goto(url)
            t0 = time.monotonic()
            a: dict = {}
            while time.monotonic() - t0 < timeout:
                time.sleep(5)
                if not _shot(page, out, t0 + timeout - time.monotonic(), progress):
                    continue
                a = analyse(out)
                progress(f"  {time.monotonic() - t0:5.0f} s: aircraft {a['aircraft_share']:.2f}")
                if rendered(a):
                    break
            if at_s is not None and rendered(a):
                if start_png is not None:
                    Path(start_png).write_bytes(out.read_bytes())
                x, dy = TIME_FIELD
                y = a["content_bottom"] + dy
                page.mouse.dblclick(x, y)
                page.keyboard.press("Control+A")
                page.keyboard.type(f"{at_s:g}s")
                page.keyboard.press("Enter")
                time.sleep(8)
                if _shot(page, out, SHOT_TIMEOUT_S, progress):
                    a = analyse(out)
            return a
        finally:
            b.close()


# the time panel's current-time field (px in VIEWPORT; y below the panel's top border), rerun-sdk 0.41
TIME_FIELD = (390, 15)
