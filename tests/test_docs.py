"""The docs quote only what a script measured: every generated block equals its results file,
no timing or margin is typed into the prose, every relative link (and its #anchor) resolves, and
the README stays a front page: within 15 kB, linking every docs page."""

import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))

import docs_results  # noqa: E402

# measured-looking figures: wall times, speeds and rates, and margins (printed with a sign: +1.44);
# configuration inputs (a 5 ms step, I_xz = -0.088) are not measurements and may stand in prose
MEASURED = re.compile(
    r"\b\d+(\.\d+)?\s?(ms wall|ms per|s wall|x real time|runs/s|msg/s|MB/s|Hz; |us\b|µs|"
    r"microseconds|s a scenario|x faster)|\+\d+\.\d\d+\b"
)


def _prose(text: str) -> str:
    """The text outside generated blocks and code fences."""
    text = docs_results.BLOCK.sub("", text)
    return re.sub(r"```.*?```", "", text, flags=re.S)


def test_every_generated_block_equals_its_results_file():
    assert docs_results.stale_blocks() == []  # else: python tools/docs_results.py --write


def test_every_block_has_a_renderer_and_a_results_file():
    names = [n for p in docs_results.DOCS for n, _ in docs_results.blocks(p.read_text())]
    assert names, "no generated blocks found"
    for n in names:
        assert n in docs_results.RENDERERS, n
    assert set(docs_results.RENDERERS) <= set(names)  # no renderer is left unused


@pytest.mark.parametrize("path", docs_results.DOCS, ids=lambda p: p.name)
def test_no_measured_figure_outside_the_blocks(path):
    hits = [m.group(0) for m in MEASURED.finditer(_prose(path.read_text()))]
    assert hits == [], f"{path.name}: move these into a generated block: {hits}"


def _slug(heading: str) -> str:
    """GitHub's anchor for a heading: link text kept, lower case, punctuation dropped, spaces to -."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)
    text = re.sub(r"<[^>]+>", "", text).strip().lower()
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    """Every heading anchor of a Markdown file (outside code fences), repeats numbered as GitHub."""
    text = re.sub(r"^```.*?^```", "", path.read_text(), flags=re.S | re.M)
    seen: dict[str, int] = {}
    out = set()
    for m in re.finditer(r"^#{1,6}[ \t]+(.+?)[ \t#]*$", text, flags=re.M):
        slug = _slug(m.group(1))
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        out.add(slug if n == 0 else f"{slug}-{n}")
    return out


def test_slugs_follow_github():
    assert _slug("Rerun (`mars-deploy view`, rerun-sdk 0.41.0)") == (
        "rerun-mars-deploy-view-rerun-sdk-0410"
    )
    assert _slug("Evaluation (Sec. 5.2)") == "evaluation-sec-52"
    assert _slug("`integrator.rtol` and T_SR") == "integratorrtol-and-t_sr"


@pytest.mark.parametrize("path", docs_results.DOCS, ids=lambda p: p.name)
def test_relative_links_resolve(path):
    """Every relative link names an existing file, and a #fragment an existing heading of it."""
    for target in re.findall(r"\]\(([^)\s]+)\)", path.read_text()):
        if re.match(r"[a-z]+:", target):
            continue
        file, _, anchor = target.partition("#")
        dest = (path.parent / file) if file else path
        assert dest.exists(), f"{path.name}: {target}"
        if anchor and dest.suffix == ".md":
            assert anchor in _anchors(dest), f"{path.name}: {target} names no heading of {file}"


README = ROOT / "README.md"
PAGES = sorted((ROOT / "docs").glob("*.md"))


def test_the_readme_is_a_front_page():
    assert len(README.read_bytes()) <= 15_000, "README.md: move detail into docs/*.md"


def test_the_readme_links_every_docs_page():
    text = README.read_text()
    assert len(PAGES) >= 3
    for page in PAGES:
        assert f"](docs/{page.name})" in text or f"](docs/{page.name}#" in text, page.name


def test_the_readme_keeps_the_two_commands():
    """CI runs .ci/run, which runs `make test`: the README's test command."""
    text = README.read_text()
    assert "## Set-up: two commands" in text
    assert "make demo" in text and "make test" in text
    assert "make test" in (ROOT / ".ci" / "run").read_text()


def test_the_configuration_table_is_generated_from_the_declarations():
    from sim_core.config import declared_keys, reference_markdown

    text = (ROOT / "docs" / "configuration.md").read_text()
    table = reference_markdown()
    assert dict(docs_results.blocks(text))["config"] == table  # else: docs_results.py --write
    for key, _, s in declared_keys():
        assert f"| `{key}` |" in table, key
        assert s.doc.replace("|", "\\|") in table, key
    # the command line's --config / --set, which the table documents, links to it
    assert "[configuration.md](configuration.md)" in (ROOT / "docs" / "commands.md").read_text()


def test_the_documented_example_sequencer_runs(tmp_path, monkeypatch):
    """docs/fsil.md's example sequencer, run as a user would: left at once, right at 60 deg."""
    from sim_core import load_config
    from sim_core.simulation import simulate

    cfg = load_config()
    text = (ROOT / "docs" / "fsil.md").read_text()
    code = next(b for b in text.split("```python")[1:] if "class RightAtSixty" in b)
    (tmp_path / "documented_fsw.py").write_text(code.split("```")[0])
    monkeypatch.syspath_prepend(str(tmp_path))
    r = simulate(cfg.replace(**{"flight_software.sequencer": "documented_fsw:RightAtSixty"}))
    frames = r.flight.frames
    rel = {e.wing: e.t for e in r.events if e.kind == "release"}
    assert rel["left"] == 0.0
    first = next(f for f in frames if f.encoder_valid[1] and f.encoder_angle[1] >= 1.047)
    assert rel["right"] == first.t
