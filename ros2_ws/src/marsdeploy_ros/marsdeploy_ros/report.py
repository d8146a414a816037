"""The report of a suite run (``mars-deploy fsil --report DIR``): ``report.md`` (Markdown) and
``report.html`` (one self-contained page: no script, no file or network fetch besides the links
to each scenario's recording and logs), the scenarios that did not meet their expectation first.

At the top: the suite's counts (met, missed, errors, not run) and wall time, then one row per
scenario (its tags, which way it ran, its outcome, the expected and the given verdict, the three
margins). For each scenario: its outcome, every unmet expectation (what was expected, what came,
when) and, for one on a signal (a hold, or a crossing a window depends on), the signal over its
window with the bound and the sample that matters (``SignalView``); an error's traceback; the
three margins and each one's signal over the run with its limits (the closest sample marked); an
event timeline (the run's events from its trace, else the verdict's release and lock times and
its end); the links to its recording and logs, and the two commands that rerun it (offline, the
graph). The plots are inline SVG (``report_plots``), drawn from the run's trace: the offline
worker's trace file or the recording.
"""

from __future__ import annotations

import html
import math
import os
from datetime import UTC, datetime
from pathlib import Path
from urllib.parse import quote

import numpy as np

from sim_core.evaluation import MARGIN_SERIES, eq13
from sim_core.expectations import MARGIN_UNITS, miss_line
from sim_core.interface.names import MARGIN_NAMES, WING_NAMES
from sim_core.trace import EVENT_NAMES, SIGNALS

from .outcomes import ERROR, MET, NOT_MET, NOT_RUN
from .report_plots import signal_svg

ORDER = {NOT_MET: 0, ERROR: 1, NOT_RUN: 2, MET: 3}  # the failing first
COLOURS = {NOT_MET: "#c62828", ERROR: "#ef6c00", NOT_RUN: "#757575", MET: "#2e7d32"}
TIMELINE_W, TIMELINE_H, PAD = 720, 64, 40  # px of an event timeline
CLUSTER_PX = 10  # px: events closer than this on the timeline share one number


def ordered(results: list[dict]) -> list[dict]:
    """The results with the failing first (not met, error, not run, met), suite order within."""
    return sorted(results, key=lambda r: ORDER[r["outcome"]])


def events_of(r: dict, trace=None) -> list[tuple[float, str]]:
    """(sim time s, event name) of a scenario's run: every event of its ``trace`` when there is
    one, else the verdict's releases, locks and end."""
    if trace is not None:
        rank = {n: i for i, n in enumerate(EVENT_NAMES)}  # equal times: started first, ...
        pairs = [(t, name) for name, times in trace.events.items() for t in times]
        return sorted(pairs, key=lambda p: (p[0], rank.get(p[1], len(rank))))
    v = r.get("verdict") or {}
    out = []
    for kind, key in (("release", "release_time"), ("lock", "lock_time")):
        for w in WING_NAMES:
            t = (v.get(key) or {}).get(w)
            if t is not None:
                out.append((float(t), f"{kind}.{w}"))
    if v.get("t_end") is not None:
        out.append((float(v["t_end"]), "finished"))
    return sorted(out)


def ran(ev: list[tuple[float, str]]) -> bool:
    """Whether the events show a run: anything beyond its start (a scenario that never started,
    or stopped at its first instant, has no timeline to draw)."""
    return any(name != "started" for _, name in ev)


def error_text(r: dict) -> str | None:
    """What an error entry shows beneath its message: the stacks at a hang, else the traceback,
    else the node's log (JUnit's <error> text)."""
    if r["outcome"] != ERROR:
        return None
    e = r.get("error") or {}
    return e.get("stacks") or e.get("traceback") or e.get("log") or None


def _margins(r: dict) -> dict[str, float | None]:
    m = (r.get("verdict") or {}).get("margins") or {}
    return {k: m.get(k) for k in MARGIN_NAMES}


def _fmt_margin(name: str, v: float | None) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:+.3f}{MARGIN_UNITS[name]}"


def _link(path: str | None, base: Path) -> str | None:
    """``path`` relative to the report's folder (so the folder moves as one) as a URL path
    (``#``, ``%``, ``?`` and spaces escaped), None if absent."""
    if not path or not Path(path).exists():
        return None
    return quote(os.path.relpath(Path(path).resolve(), base.resolve()))


def _tally(results: list[dict]) -> dict[str, int]:
    """How many scenarios had each outcome."""
    return {k: sum(r["outcome"] == k for r in results) for k in ORDER}


def _count_cells(results: list[dict], wall: float) -> list[tuple[str, str]]:
    """The suite's summary: (heading, value) for met, missed, errors, not run, time."""
    n = _tally(results)
    return [
        ("met", str(n[MET])),
        ("missed", str(n[NOT_MET])),
        ("errors", str(n[ERROR])),
        ("not run", str(n[NOT_RUN])),
        ("time", f"{wall:.1f} s"),
    ]


def miss_views(r: dict) -> list[dict]:
    """The signal view of every signal an unmet expectation names (SignalView.to_dict)."""
    return [v for m in r.get("misses") or [] for v in m.get("signals") or []]


def miss_plot(view: dict, trace) -> str:
    """A miss's signal over its window (a little either side), the window shaded, its bounds
    dashed, the sample that matters circled."""
    t, v = trace.signal(view["signal"])
    span = max(view["t1"] - view["t0"], 0.05)
    mark = tuple(view["mark"]) if view.get("mark") else None
    title = f"{view['signal']} ({view['what']})"
    return signal_svg(
        t,
        v,
        title=title,
        unit=SIGNALS.get(view["signal"], ("",))[0],
        t0=max(0.0, view["t0"] - 0.1 * span),
        t1=view["t1"] + 0.1 * span,
        lo=view.get("lo"),
        hi=view.get("hi"),
        mark=mark,
        window=(view["t0"], view["t1"]),
        css_class="signal miss-signal",
    )


def closest(t: np.ndarray, v: np.ndarray, lo: float | None, hi: float | None):
    """(t, value) of the sample with the smallest Eq. (13) margin (None: no sample with data)."""
    ok = np.flatnonzero(np.isfinite(v))
    if not ok.size:
        return None
    k = min(ok, key=lambda i: eq13(v[i], v[i], lo, hi))
    return float(t[k]), float(v[k])


def margin_plots(r: dict, trace) -> list[str]:
    """Each margin's series over the run with its limits (the scenario's), the sample closest to
    them circled; the title gives the verdict's margin (from the refined peaks)."""
    limits = r.get("limits") or {}
    m = _margins(r)
    out = []
    for name in MARGIN_NAMES:
        series = MARGIN_SERIES[name]
        t, v = trace.signal(series)
        if not t.size or name not in limits:
            continue
        lo, hi = limits[name]
        title = f"{name}: {series} against its limits (margin {_fmt_margin(name, m[name])})"
        out.append(
            signal_svg(
                t,
                v,
                title=title,
                unit=MARGIN_UNITS[name].strip(),
                lo=lo,
                hi=hi,
                mark=closest(t, v, lo, hi),
                css_class="signal margin-signal",
            )
        )
    return out


def _counts(results: list[dict]) -> str:
    n = _tally(results)
    return f"{n[MET]} of {len(results)} met" + "".join(
        f", {n[k]} {k}" for k in (NOT_MET, ERROR, NOT_RUN) if n[k]
    )


def markdown(suite: str, results: list[dict], wall: float, started: float, base: Path,
             events: dict[str, list]) -> str:  # fmt: skip
    """The Markdown report (a summary table, then one section per scenario, failing first)."""
    when = datetime.fromtimestamp(started, UTC).isoformat(timespec="seconds")
    counts = _count_cells(results, wall)
    lines = [
        f"# fsil report: {suite}",
        "",
        f"{_counts(results)}; {wall:.1f} s of wall time; started {when}.",
        "",
        "| " + " | ".join(k for k, _ in counts) + " |",
        "|" + "---|" * len(counts),
        "| " + " | ".join(v for _, v in counts) + " |",
        "",
        "| scenario | tags | ran | outcome | expected | got | " + " | ".join(MARGIN_NAMES) + " |",
        "|---|---|---|---|---|---|" + "---|" * len(MARGIN_NAMES),
    ]
    for r in ordered(results):
        m = _margins(r)
        cells = [
            f"[{r['name']}](#{_anchor(r['name'])})",
            _tags(r),
            r.get("executor") or "-",
            r["outcome"],
            r["expect"].get("status") or "any",
            r.get("status") or "-",
            *(_fmt_margin(k, m[k]) for k in MARGIN_NAMES),
        ]
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    for r in ordered(results):
        anchor = f'<a id="{_anchor(r["name"])}"></a>'  # the summary's link, whatever the renderer
        lines += ["", anchor, "", f"## {r['name']}", "", f"**{r['outcome']}**: {r['message']}", ""]
        lines += [f"- {miss_line(miss)}" for miss in r.get("misses") or []]
        for view in miss_views(r):
            mark = view.get("mark")
            at = "" if not mark else f"; marked: {_value(mark[1])} at {mark[0]:.4f} s"
            lines.append(
                f"  - {view['signal']} ({view['what']}) from {view['t0']:.4f} to "
                f"{view['t1']:.4f} s, bounds {_value(view.get('lo'))} .. {_value(view.get('hi'))}"
                f"{at} (plotted in report.html)"
            )
        err = error_text(r)
        if err:
            lines += ["```", err.rstrip("\n"), "```"]
        ev = events.get(r["name"]) or []
        if ran(ev):
            lines += ["", "Events: " + ", ".join(f"{name} {t:.3f} s" for t, name in ev) + "."]
        for what, key in (("recording", "recording"), ("logs", "logs")):
            rel = _link(r.get(key), base)
            if rel:
                lines += ["", f"{what.capitalize()}: [{rel}]({rel})"]
        repro = r.get("repro") or {}
        if repro:
            lines += ["", "```", *(repro[k] for k in ("offline", "graph") if repro.get(k)), "```"]
    return "\n".join(lines) + "\n"


def _value(x: float | None) -> str:
    return "-" if x is None else f"{x:.6g}"


def _tags(r: dict) -> str:
    return ", ".join(t for t in (r.get("properties") or {}).get("tags", "").split(",") if t)


def _anchor(name: str) -> str:
    """A scenario's id in the page (the summary links to it): letters, digits, - and _."""
    return "".join(c if c.isalnum() or c in "-_" else "-" for c in name.lower())


def timeline_svg(ev: list[tuple[float, str]], misses: list[dict]) -> str:
    """An event timeline as inline SVG: the sim-time axis, one marker per event (its name and
    time in its tooltip) numbered as in the event list beside it (events closer than a few
    pixels share one number range), a red mark at each unmet expectation's time."""
    t_max = max([t for t, _ in ev] + [m["t"] for m in misses if m.get("t") is not None] + [1e-3])
    scale = (TIMELINE_W - 2 * PAD) / t_max

    def x(t: float) -> float:
        return PAD + t * scale

    y = TIMELINE_H - 22
    parts = [
        f'<svg class="timeline" width="{TIMELINE_W}" height="{TIMELINE_H}" '
        f'viewBox="0 0 {TIMELINE_W} {TIMELINE_H}" role="img" aria-label="event timeline">',
        f'<line x1="{PAD}" y1="{y}" x2="{TIMELINE_W - PAD}" y2="{y}" stroke="#444"/>',
        f'<text x="{PAD}" y="{TIMELINE_H - 4}" font-size="10">0 s</text>',
        f'<text x="{TIMELINE_W - PAD}" y="{TIMELINE_H - 4}" font-size="10" '
        f'text-anchor="end">{t_max:.3f} s</text>',
    ]
    clusters: list[list[int]] = []  # indices of events drawn at one place
    for i, (t, _) in enumerate(ev):
        if clusters and x(t) - x(ev[clusters[-1][0]][0]) < CLUSTER_PX:
            clusters[-1].append(i)
        else:
            clusters.append([i])
    for k, members in enumerate(clusters):
        for i in members:
            t, name = ev[i]
            parts.append(
                f'<circle class="event" cx="{x(t):.1f}" cy="{y}" r="4" fill="#1565c0">'
                f"<title>{html.escape(name)} at {t:.4f} s</title></circle>"
            )
        label = f"{members[0] + 1}" + (f"-{members[-1] + 1}" if len(members) > 1 else "")
        dy = 12 * (k % 2)  # neighbouring numbers on two rows
        parts.append(
            f'<text x="{x(ev[members[0]][0]):.1f}" y="{y - 8 - dy}" font-size="10" '
            f'text-anchor="middle">{label}</text>'
        )
    for m in misses:
        if m.get("t") is not None:
            parts.append(
                f'<line class="miss" x1="{x(m["t"]):.1f}" y1="{y - 10}" x2="{x(m["t"]):.1f}" '
                f'y2="{y + 10}" stroke="#c62828" stroke-width="3">'
                f"<title>{html.escape(m['expected'])}</title></line>"
            )
    parts.append("</svg>")
    items = "".join(f"<li>{html.escape(name)} {t:.4f} s</li>" for t, name in ev)
    return "".join(parts) + f'<ol class="events">{items}</ol>'


STYLE = """
body{font-family:sans-serif;margin:2em;max-width:60em;color:#222}
table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:.2em .5em;text-align:left}
section{border-left:6px solid #ccc;padding:.2em 1em;margin:1.5em 0}
.outcome{font-weight:bold}pre{background:#f4f4f4;padding:.5em;overflow-x:auto}
ol.events{columns:3;font-size:.85em;margin-top:0}
#counts td{text-align:right}.plot{margin:.5em 0}
"""


def html_page(suite: str, results: list[dict], wall: float, started: float, base: Path,
              events: dict[str, list], traces: dict | None = None) -> str:  # fmt: skip
    """The self-contained HTML report (inline style and SVG; links to the recordings); the
    signal plots of each scenario with a trace in ``traces`` (name -> sim_core.trace.Trace)."""
    traces = traces or {}
    e = html.escape
    when = datetime.fromtimestamp(started, UTC).isoformat(timespec="seconds")
    counts = _count_cells(results, wall)
    rows = []
    for r in ordered(results):
        m = _margins(r)
        rows.append(
            "<tr>"
            f'<td><a href="#{_anchor(r["name"])}">{e(r["name"])}</a></td>'
            f'<td class="tags">{e(_tags(r))}</td><td class="ran">{e(r.get("executor") or "-")}</td>'
            f'<td style="color:{COLOURS[r["outcome"]]}">{e(r["outcome"])}</td>'
            f"<td>{e(r['expect'].get('status') or 'any')}</td><td>{e(r.get('status') or '-')}</td>"
            + "".join(f"<td>{e(_fmt_margin(k, m[k]))}</td>" for k in MARGIN_NAMES)
            + "</tr>"
        )
    sections = []
    for r in ordered(results):
        misses = r.get("misses") or []
        body = [
            f'<section id="{_anchor(r["name"])}" class="scenario" data-outcome="{e(r["outcome"])}"'
            f' style="border-color:{COLOURS[r["outcome"]]}">',
            f"<h2>{e(r['name'])}</h2>",
            f'<p><span class="outcome" style="color:{COLOURS[r["outcome"]]}">{e(r["outcome"])}'
            f"</span>: {e(r['message'])}</p>",
        ]
        trace = traces.get(r["name"])
        if misses:
            body.append(
                '<ul class="misses">'
                + "".join(f"<li>{e(miss_line(x))}</li>" for x in misses)
                + "</ul>"
            )
        if trace is not None:
            body += [f'<div class="plot">{miss_plot(v, trace)}</div>' for v in miss_views(r)]
        err = error_text(r)
        if err:
            body.append(f'<pre class="error">{e(err)}</pre>')
        m = _margins(r)
        body.append(
            '<table class="margins"><tr>'
            + "".join(f"<th>{e(k)}</th>" for k in MARGIN_NAMES)
            + "</tr><tr>"
            + "".join(f"<td>{e(_fmt_margin(k, m[k]))}</td>" for k in MARGIN_NAMES)
            + "</tr></table>"
        )
        if trace is not None:
            plots = margin_plots(r, trace)
            if plots:
                body.append(
                    '<details class="margins-over-time"><summary>margins over time</summary>'
                    + "".join(f'<div class="plot">{p}</div>' for p in plots)
                    + "</details>"
                )
        ev = events.get(r["name"]) or []
        if ran(ev):
            body.append(timeline_svg(ev, misses))
        links = []
        for what, key in (("recording", "recording"), ("logs", "logs")):
            rel = _link(r.get(key), base)
            if rel:
                links.append(f'<a class="{what}" href="{e(rel)}">{what}</a>')
        if links:
            body.append("<p>" + " | ".join(links) + "</p>")
        repro = r.get("repro") or {}
        if repro:
            body.append(
                "<pre>"
                + "\n".join(e(repro[k]) for k in ("offline", "graph") if repro.get(k))
                + "</pre>"
            )
        body.append("</section>")
        sections.append("\n".join(body))
    head = (
        "<th>scenario</th><th>tags</th><th>ran</th><th>outcome</th><th>expected</th><th>got</th>"
        + "".join(f"<th>{e(k)}</th>" for k in MARGIN_NAMES)
    )
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>fsil report: {e(suite)}</title><style>{STYLE}</style></head><body>"
        f"<h1>fsil report: {e(suite)}</h1>"
        f'<p id="summary">{e(_counts(results))}; {wall:.1f} s of wall time; started {e(when)}.</p>'
        '<table id="counts"><tr>'
        + "".join(f"<th>{e(k)}</th>" for k, _ in counts)
        + "</tr><tr>"
        + "".join(f'<td class="{e(k)}">{e(v)}</td>' for k, v in counts)
        + "</tr></table>"
        f'<table id="summary-table"><tr>{head}</tr>{"".join(rows)}</table>'
        + "\n".join(sections)
        + "</body></html>\n"
    )


def write_report(out_dir: str | Path, suite: str, results: list[dict], wall: float,
                 started: float) -> tuple[Path, Path]:  # fmt: skip
    """Write ``report.md`` and ``report.html`` into ``out_dir`` (atomically each); the events
    of each scenario from its recording when it has one (sim_core.trace), else its verdict."""
    from sim_core.fileio import atomic_write_text

    base = Path(out_dir)
    base.mkdir(parents=True, exist_ok=True)
    events, traces = {}, {}
    for r in results:
        trace = trace_of(r)
        if trace is not None:
            traces[r["name"]] = trace
        events[r["name"]] = events_of(r, trace)
    md, page = base / "report.md", base / "report.html"
    atomic_write_text(md, markdown(suite, results, wall, started, base, events))
    atomic_write_text(page, html_page(suite, results, wall, started, base, events, traces))
    return md, page


def trace_of(r: dict):
    """A scenario's Trace: the one its executor left (the offline worker's), else its
    recording's; None when it has neither (or the recording gives none)."""
    from sim_core.trace import load_trace, recording_trace

    if r.get("trace_file") and Path(r["trace_file"]).exists():
        return load_trace(r["trace_file"])
    if r.get("recording") and Path(r["recording"]).exists():
        return recording_trace(r["recording"])[0]
    return None
