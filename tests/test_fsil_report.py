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
  - name: wrong_status
    expect: {status: danger}
  - name: boom
    sequencer: "misbehaving_fsw:Boom"
"""


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    import contextlib
    import shutil

    d = tmp_path_factory.mktemp("report")
    shutil.copy(Path(__file__).with_name("misbehaving_fsw.py"), d)  # imported from the cwd
    suite = d / "suite.yaml"
    suite.write_text(SUITE)
    argv = ["fsil", str(suite), "--report", str(d / "out"), "--record", str(d / "rec")]
    with contextlib.chdir(d):
        assert main([*argv, "--domain-id", str(fresh_domain())]) == 1
    return d / "out"


def test_the_markdown_report_puts_the_failing_first(report):
    md = (report / "report.md").read_text()
    assert md.startswith("# fsil report: suite\n\n1 of 4 met, 2 not met, 1 error;")
    heads = [ln[3:] for ln in md.splitlines() if ln.startswith("## ")]
    assert heads == ["too_slow", "wrong_status", "boom", "on_time"]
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
            assert page.inner_text("#summary").startswith("1 of 4 met, 2 not met, 1 error")
            sections = page.query_selector_all("section.scenario")
            assert [s.get_attribute("id") for s in sections] == [
                "too_slow",
                "wrong_status",
                "boom",
                "on_time",
            ]
            assert [s.get_attribute("data-outcome") for s in sections] == [
                "not met",
                "not met",
                "error",
                "met",
            ]
            assert "RuntimeError: boom" in sections[2].query_selector("pre.error").inner_text()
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
