"""`mars-deploy fsil --report DIR`: the suite's Markdown report and its self-contained HTML page,
the failing scenarios first, each with its margins, event timeline, recording link and rerun
commands; the page is opened in headless Chromium and read back from the rendered DOM."""

from __future__ import annotations

from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest
from conftest import fresh_domain, require, require_browser

require("rclpy")
require("marsdeploy_ros")

from sim_core.cli import main  # noqa: E402

SUITE = """\
defaults: {sequencer: closed_loop}
scenarios:
  - name: on_time
    expect: {status: success, events: [{event: release.left, within: [0, 0.01]}]}
  - name: too_slow
    expect:
      status: success
      events: [{event: lock.right, before: 0.5}]
      order: [release.right, release.left]
  - name: held_and_crossed
    tags: [signals, latch]
    expect:
      crossings: {left_past_150: {signal: encoder.left, above: 150}}
      events: [{event: release.right, before: left_past_150 - 0.2}]
      holds: [{signal: theta.left, min: 179.99, max: 180.01, from: lock.left}]
  - name: wrong_status
    expect: {status: danger}
  - name: boom
    sequencer: "misbehaving_fsw:Boom"
"""
ORDER = ["too_slow", "held_and_crossed", "wrong_status", "boom", "on_time"]  # failing first


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    import contextlib
    import io
    import shutil

    d = tmp_path_factory.mktemp("report")
    shutil.copy(Path(__file__).with_name("misbehaving_fsw.py"), d)  # imported from the cwd
    suite = d / "suite.yaml"
    suite.write_text(SUITE)
    argv = ["fsil", str(suite), "--report", str(d / "out"), "--record", str(d / "rec"), "--json"]
    out = io.StringIO()
    with contextlib.chdir(d), contextlib.redirect_stdout(out):
        assert main([*argv, "--domain-id", str(fresh_domain())]) == 1
    (d / "results.json").write_text(out.getvalue())  # what --json printed
    return d / "out"


def test_the_markdown_report_puts_the_failing_first(report):
    md = (report / "report.md").read_text()
    assert md.startswith("# fsil report: suite\n\n1 of 5 met, 3 not met, 1 error;")
    heads = [ln[3:] for ln in md.splitlines() if ln.startswith("## ")]
    assert heads == ORDER
    # the suite's counts at the top, then one row per scenario with its tags and executor
    lines = md.splitlines()
    i = lines.index("| met | missed | errors | not run | time |")
    assert lines[i + 2].startswith("| 1 | 3 | 1 | 0 | ") and lines[i + 2].endswith(" s |")
    head = next(ln for ln in lines if ln.startswith("| scenario"))
    row = next(ln for ln in lines if ln.startswith("| [held_and_crossed]"))
    cells = dict(zip(head.split(" | "), row.split(" | "), strict=True))
    assert (cells["tags"], cells["ran"]) == ("signals, latch", "graph")
    # a signal's miss says what the page plots: the signal, its window and the marked sample
    held = md[md.index("## held_and_crossed") : md.index("## wrong_status")]
    assert (
        "  - theta.left (hold) from " in held
        and "  - encoder.left (crossing left_past_150)" in held
    )
    # an error's entry carries its traceback, the user's frame in it
    boom = md[md.index("## boom") : md.index("## on_time")]
    assert "RuntimeError: boom" in boom and "misbehaving_fsw.py" in boom and "```" in boom
    assert "- expected lock.right at or before 0.5000 s; got lock.right at" in md
    assert "mars-deploy simulate --scenario" in md and "suite.yaml::too_slow" in md
    assert "Recording: [../rec/001-too_slow.mcap](../rec/001-too_slow.mcap)" in md


def test_the_html_report_in_headless_chromium(report):
    from marsdeploy_tools.webshot import CHROMIUM_ARGS

    exe = require_browser()
    sync_api = require("playwright.sync_api")
    page_file = report / "report.html"
    requests = []
    with sync_api.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
        try:
            page = b.new_page(viewport={"width": 1200, "height": 900})
            page.on("request", lambda req: requests.append(req.url))
            page.goto(page_file.resolve().as_uri())
            assert page.title() == "fsil report: suite"
            assert page.inner_text("#summary").startswith("1 of 5 met, 3 not met, 1 error")
            counts = {
                c.get_attribute("class"): c.inner_text()
                for c in page.query_selector_all("#counts td")
            }
            assert {k: v for k, v in counts.items() if k != "time"} == {
                "met": "1",
                "missed": "3",
                "errors": "1",
                "not run": "0",
            }
            assert counts["time"].endswith(" s")
            tags = [c.inner_text() for c in page.query_selector_all("#summary-table td.tags")]
            assert tags[1] == "signals, latch"
            ran = {c.inner_text() for c in page.query_selector_all("#summary-table td.ran")}
            assert ran == {"graph"}
            sections = page.query_selector_all("section.scenario")
            assert [s.get_attribute("id") for s in sections] == ORDER
            assert [s.get_attribute("data-outcome") for s in sections] == [
                "not met",
                "not met",
                "not met",
                "error",
                "met",
            ]
            assert "RuntimeError: boom" in sections[3].query_selector("pre.error").inner_text()
            _check_signal_plots(sections[1], report)
            slow = sections[0]
            # the timeline is drawn: an axis, the run's events from its recording, the misses
            svg = slow.query_selector("svg.timeline")
            box = svg.bounding_box()
            assert box["width"] > 600 and box["height"] > 40
            names = [c.text_content() for c in slow.query_selector_all("svg.timeline circle title")]
            assert any(n.startswith("release_command.right at") for n in names), names
            assert any(n.startswith("lock.right at") for n in names) and len(names) >= 6
            assert len(slow.query_selector_all("svg.timeline line.miss")) == 2
            misses = [li.inner_text() for li in slow.query_selector_all("ul.misses li")]
            assert len(misses) == 2 and "(t = " in misses[0]
            margins = slow.query_selector("table.margins").inner_text()
            assert "hinge_moment" in margins and "N m" in margins
            # the recording's link leads to the scenario's own file
            href = slow.query_selector("a.recording").get_attribute("href")
            target = Path(unquote(urlparse(page.url).path)).parent / href
            assert target.resolve() == (report.parent / "rec" / "001-too_slow.mcap").resolve()
            assert target.stat().st_size > 0
            assert "mars-deploy fsil" in slow.query_selector("pre").inner_text()
            png = page.screenshot(full_page=True)
            assert len(png) > 20_000  # a drawn page, not a blank one
        finally:
            b.close()
    # self-contained: the page fetched nothing but itself
    assert requests == [page_file.resolve().as_uri()]


def _check_signal_plots(section, report) -> None:
    """The failed hold and the crossing a late event depends on: each signal drawn over its
    window (shaded) with its bound dashed and the sample that matters circled at the time and
    value the miss gives; each margin's series over the run with both limits."""
    import json

    (r,) = [
        x
        for x in json.loads((report.parent / "results.json").read_text())["scenarios"]
        if x["name"] == "held_and_crossed"
    ]
    views = [v for m in r["misses"] for v in m.get("signals", [])]
    assert [v["what"] for v in views] == ["crossing left_past_150", "hold"]
    plots = section.query_selector_all("svg.miss-signal")
    assert len(plots) == 2
    for svg, v in zip(plots, views, strict=True):
        box = svg.bounding_box()
        assert box["width"] > 600 and box["height"] > 150
        assert svg.get_attribute("aria-label") == f"{v['signal']} ({v['what']})"
        assert svg.query_selector("polyline.trace") is not None
        assert svg.query_selector("rect.window") is not None
        bounds = [b.text_content() for b in svg.query_selector_all("line.bound title")]
        want = [f"{k} bound {v[k]:g} deg" for k in ("lo", "hi") if v[k] is not None]
        assert bounds == want
        t, value = v["mark"]
        title = svg.query_selector("circle.mark title").text_content()
        assert title == f"{value:.6g} deg at {t:.4f} s"
    hold = views[1]
    assert hold["mark"][1] > 180.01  # the first sample outside, above the upper bound
    section.query_selector("details.margins-over-time summary").click()
    margins = section.query_selector_all("svg.margin-signal")
    assert len(margins) == 3
    labels = [m.get_attribute("aria-label") for m in margins]
    assert labels[1].startswith("hinge_moment: hinge_moment against its limits (margin +")
    assert len(margins[0].query_selector_all("line.bound")) == 2  # load factor: -3 and 5
    assert margins[1].query_selector("line.bound title").text_content() == "hi bound 18 N m"
    assert margins[1].bounding_box()["height"] > 150  # drawn once opened


def test_a_scenario_that_never_started_has_no_timeline(tmp_path):
    """An error before the run's first step (a node that never joined, say) has the error's
    text and no timeline: nothing happened to draw (once an axis with a lone start)."""
    from marsdeploy_ros.report import html_page, markdown

    r = {
        "name": "never",
        "outcome": "error",
        "message": "error: the release_sequencer never joined the graph",
        "expect": {},
        "error": {"kind": "timeout", "log": "waiting for release_sequencer"},
    }
    events = {"never": [(0.0, "started")]}
    page = html_page("s", [r], 1.0, 0.0, tmp_path, events)
    assert "<svg" not in page and '<pre class="error">waiting for release_sequencer' in page
    md = markdown("s", [r], 1.0, 0.0, tmp_path, events)
    assert "Events:" not in md and "waiting for release_sequencer" in md


def test_a_long_signal_keeps_its_envelope_and_its_gaps():
    """20 000 samples drawn in a 640-px plot: a one-sample spike is still the plot's highest
    point, a gap without data (NaN) breaks the line in two, no sample lies outside the frame's
    x range, and close tick values keep distinct labels."""
    import re

    import numpy as np
    from marsdeploy_ros.report_plots import PLOT_W, RIGHT, TOP, _ticks, signal_svg

    t = np.linspace(0.0, 10.0, 20_000)
    v = np.sin(t)
    v[12_345] = 5.0  # a latch's ring: one sample
    v[15_000:15_100] = np.nan
    svg = signal_svg(t, v, title="x", hi=4.0, mark=(float(t[12_345]), 5.0))
    lines = re.findall(r'<polyline class="trace" points="([^"]+)"', svg)
    assert len(lines) == 2  # the gap
    pts = [tuple(map(float, p.split(","))) for line in lines for p in line.split()]
    assert len(pts) < 4 * PLOT_W  # reduced, not 20 000 points
    top = min(pts, key=lambda p: p[1])  # the highest point drawn (SVG's y grows downwards)
    mark = re.search(r'class="mark" cx="([\d.]+)" cy="([\d.]+)"', svg)
    assert top == pytest.approx((float(mark[1]), float(mark[2])), abs=0.11)  # the spike
    assert top[1] > TOP  # inside the frame: the value axis spans it
    assert max(x for x, _ in pts) <= PLOT_W - RIGHT + 1e-9
    labels = [label for _, label in _ticks(180.0, 180.2, 4)]
    assert labels == ["180.00", "180.05", "180.10", "180.15", "180.20"]
