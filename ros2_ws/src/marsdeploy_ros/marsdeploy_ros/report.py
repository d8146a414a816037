"""The report of a suite run (``mars-deploy fsil --report DIR``): ``report.md`` (Markdown) and
``report.html`` (one self-contained page: no script, no file or network fetch besides the links
to each scenario's recording and logs), the scenarios that did not meet their expectation first.

For each scenario: its outcome, the expected and the given verdict, every unmet expectation
(what was expected, what came, when), the three margins, an event timeline (the run's events
from its recording when it was recorded, else the verdict's release and lock times and its end),
the links to its recording and logs, and the two commands that rerun it (offline, the graph).
"""

from __future__ import annotations

import html
import math
import os
from datetime import UTC, datetime
from pathlib import Path
from urllib.parse import quote

from sim_core.expectations import MARGIN_UNITS, miss_line
from sim_core.interface.names import MARGIN_NAMES, WING_NAMES
from sim_core.trace import EVENT_NAMES

from .outcomes import ERROR, MET, NOT_MET, NOT_RUN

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


def _counts(results: list[dict]) -> str:
    n = {k: sum(r["outcome"] == k for r in results) for k in ORDER}
    return f"{n[MET]} of {len(results)} met" + "".join(
        f", {n[k]} {k}" for k in (NOT_MET, ERROR, NOT_RUN) if n[k]
    )


def markdown(suite: str, results: list[dict], wall: float, started: float, base: Path,
             events: dict[str, list]) -> str:  # fmt: skip
    """The Markdown report (a summary table, then one section per scenario, failing first)."""
    when = datetime.fromtimestamp(started, UTC).isoformat(timespec="seconds")
    lines = [
        f"# fsil report: {suite}",
        "",
        f"{_counts(results)}; {wall:.1f} s of wall time; started {when}.",
        "",
        "| scenario | outcome | expected | got | " + " | ".join(MARGIN_NAMES) + " |",
        "|---|---|---|---|" + "---|" * len(MARGIN_NAMES),
    ]
    for r in ordered(results):
        m = _margins(r)
        cells = [
            f"[{r['name']}](#{_anchor(r['name'])})",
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
"""


def html_page(suite: str, results: list[dict], wall: float, started: float, base: Path,
              events: dict[str, list]) -> str:  # fmt: skip
    """The self-contained HTML report (inline style and SVG; links to the recordings)."""
    e = html.escape
    when = datetime.fromtimestamp(started, UTC).isoformat(timespec="seconds")
    rows = []
    for r in ordered(results):
        m = _margins(r)
        rows.append(
            "<tr>"
            f'<td><a href="#{_anchor(r["name"])}">{e(r["name"])}</a></td>'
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
        if misses:
            body.append(
                '<ul class="misses">'
                + "".join(f"<li>{e(miss_line(x))}</li>" for x in misses)
                + "</ul>"
            )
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
    head = "<th>scenario</th><th>outcome</th><th>expected</th><th>got</th>" + "".join(
        f"<th>{e(k)}</th>" for k in MARGIN_NAMES
    )
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>fsil report: {e(suite)}</title><style>{STYLE}</style></head><body>"
        f"<h1>fsil report: {e(suite)}</h1>"
        f'<p id="summary">{e(_counts(results))}; {wall:.1f} s of wall time; started {e(when)}.</p>'
        f'<table id="summary-table"><tr>{head}</tr>{"".join(rows)}</table>'
        + "\n".join(sections)
        + "</body></html>\n"
    )


def write_report(out_dir: str | Path, suite: str, results: list[dict], wall: float,
                 started: float) -> tuple[Path, Path]:  # fmt: skip
    """Write ``report.md`` and ``report.html`` into ``out_dir`` (atomically each); the events
    of each scenario from its recording when it has one (sim_core.trace), else its verdict."""
    from sim_core.fileio import atomic_write_text
    from sim_core.trace import recording_trace

    base = Path(out_dir)
    base.mkdir(parents=True, exist_ok=True)
    events = {}
    for r in results:
        trace = None
        if r.get("recording") and Path(r["recording"]).exists():
            trace, _ = recording_trace(r["recording"])
        events[r["name"]] = events_of(r, trace)
    md, page = base / "report.md", base / "report.html"
    atomic_write_text(md, markdown(suite, results, wall, started, base, events))
    atomic_write_text(page, html_page(suite, results, wall, started, base, events))
    return md, page
