"""The docs quote only what a script measured: every generated block equals its results file,
no timing or margin is typed into the prose, and every relative link resolves."""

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
    r"\b\d+(\.\d+)?\s?(ms wall|ms per|s wall|x real time|runs/s|msg/s|MB/s|Hz; )|\+\d+\.\d\d+\b"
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


@pytest.mark.parametrize("path", docs_results.DOCS, ids=lambda p: p.name)
def test_relative_links_resolve(path):
    for target in re.findall(r"\]\(([^)\s]+)\)", path.read_text()):
        if re.match(r"[a-z]+:", target) or target.startswith("#"):
            continue
        assert (path.parent / target.split("#")[0]).exists(), f"{path.name}: {target}"


def test_the_configuration_table_is_generated_from_the_declarations():
    from sim_core.config import declared_keys, reference_markdown

    text = (ROOT / "docs" / "configuration.md").read_text()
    table = reference_markdown()
    assert dict(docs_results.blocks(text))["config"] == table  # else: docs_results.py --write
    for key, _, s in declared_keys():
        assert f"| `{key}` |" in table, key
        assert s.doc.replace("|", "\\|") in table, key
    assert "[docs/configuration.md](docs/configuration.md)" in (ROOT / "README.md").read_text()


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
