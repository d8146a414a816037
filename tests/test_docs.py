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


# ---- the command-line reference -------------------------------------------------------------------
COMMANDS_MD = ROOT / "docs" / "commands.md"


def _section(reference: str, name: str) -> str:
    """The text of one command's entry in the generated reference."""
    return reference.split(f" `{name}`\n", 1)[1].split("\n#", 1)[0]


def test_the_command_reference_equals_the_parsers():
    """The index and the reference in docs/commands.md are what the parsers give now: every
    command and sub-command, each option with its value, default and help."""
    import docs_commands

    parser = docs_commands.command_parser()
    blocks = dict(docs_results.blocks(COMMANDS_MD.read_text()))
    assert blocks["commands"] == docs_commands.command_index(parser)  # else: --write
    assert blocks["command-reference"] == docs_commands.command_reference(parser)
    names = [n for n, _, _ in docs_commands.commands(parser)]
    for must in ("simulate", "trim", "grid", "montecarlo", "graph", "fsil", "mcap replay", "view"):
        assert f"mars-deploy {must}" in names  # the plugin commands included
    for name, p, _ in docs_commands.commands(parser):
        assert f"[`{name}`](#{docs_commands.anchor(name)})" in blocks["commands"]
        section = _section(blocks["command-reference"], name)
        assert docs_commands.usage(p) in section
        for a in p._actions:
            for opt in a.option_strings:  # -h, --help: in the usage, not the table
                assert "--help" in a.option_strings or f"`{opt}" in section, (name, opt)


def test_the_reference_follows_a_change_of_a_parser():
    """An option added, removed or re-worded, or a new command, changes the rendered text: the
    docs then fail the check above until regenerated."""
    import docs_commands

    from sim_core.cli import build_parser

    parser = build_parser()
    sub = docs_commands._subparsers(parser)
    fsil = sub.choices["fsil"]
    fsil.add_argument(
        "--iterations", type=int, default=3, metavar="N", help="run each scenario N times"
    )
    junit = next(a for a in fsil._actions if "--junit" in a.option_strings)
    fsil._remove_action(junit)
    rtf = next(a for a in fsil._actions if "--rtf" in a.option_strings)
    rtf.help = "a re-worded help"
    new = sub.add_parser("newcmd", help="a command added later")
    new.add_argument("--level", choices=["low", "high"], default="low", help="how much")

    reference = docs_commands.command_reference(parser)
    assert reference != dict(docs_results.blocks(COMMANDS_MD.read_text()))["command-reference"]
    section = _section(reference, "mars-deploy fsil")
    assert "| `--iterations` | `N` | `3` | run each scenario N times |" in section
    assert "[--iterations N]" in section and "--junit" not in section
    assert "| `--rtf` | `RTF` | `0.0` | a re-worded help |" in section
    assert "| `--level` | `{low,high}` | `low` | how much |" in _section(
        reference, "mars-deploy newcmd"
    )
    assert "[`mars-deploy newcmd`](#mars-deploy-newcmd) | a command added later |" in (
        docs_commands.command_index(parser)
    )


def test_the_reference_depends_on_neither_terminal_nor_machine(tmp_path):
    """Regenerated elsewhere (another directory, a 40-column terminal, no PYTHONPATH) the blocks
    are the same; no ROS node, not even rclpy, is needed; no path or host name of this machine."""
    import os
    import socket
    import subprocess

    import docs_commands

    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["COLUMNS"] = "40"
    script = (
        f"import sys; sys.path.insert(0, {str(ROOT / 'tools')!r}); import docs_results; "
        "rc = docs_results.main(['--check']); "
        "assert 'rclpy' not in sys.modules, 'rclpy imported'; sys.exit(rc)"
    )
    r = subprocess.run(
        [sys.executable, "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr
    text = docs_commands.command_index() + docs_commands.command_reference()
    for local in (str(ROOT), str(Path.home()), socket.gethostname()):
        assert local not in text, local
    for _, p, _ in docs_commands.commands(docs_commands.command_parser()):
        assert max(map(len, docs_commands.usage(p).splitlines())) <= docs_commands.USAGE_WIDTH


def test_every_option_the_docs_give_a_command_exists():
    """Each `--option` the README and docs/*.md attribute to a `mars-deploy` command (the rule:
    docs_commands.option_mentions) is an option of that command's parser."""
    assert docs_results.unknown_options() == []


def test_option_mentions_follow_the_rule():
    """Options of other programs and options named alone are not ours; a sub-command's options
    are its own; every bad mention is reported, with its line."""
    import docs_commands

    text = "\n".join(
        [
            "Run `mars-deploy fsil ... --fault` and `graph --fault none --nope`.",  # 1
            "`colcon build --symlink-install`, `rerun --serve-web --bind 0.0.0.0`, `pytest --lf`,",
            "`--no-such-option` alone, `mcap replay FILE --rate 2`, `mcap info FILE --rate 2`,",
            "`grid rescore DIR --set evaluation.load_factor=aero_lift`, `mars-deploy\nview --bad`.",
            "",
            "| command | what |",  # 7
            "|---|---|",
            "| `mars-deploy simulate` | `--json`, `--out DIR`, `--wrong`, `view --trail 1` |",
            "",
            "```sh",  # 11
            "mars-deploy graph --record a.mcap --nope  # then --not-this; mars-deploy trim --x",
            "make demo && mars-deploy simulate --F 0.7 --bogus | tee out.txt --tee-option",
            "mars-deploy fsil SUITE.yaml \\",
            "    --jobs 2 --missing",
            "ros2 run marsdeploy_ros simulator --ros-args -p x:=1",
            "```",
        ]
    )
    assert docs_commands.unknown_options({"x.md": text}) == [
        "x.md:1: `mars-deploy fsil --fault`",
        "x.md:1: `mars-deploy graph --nope`",
        "x.md:3: `mars-deploy mcap info --rate`",
        "x.md:4: `mars-deploy view --bad`",
        "x.md:9: `mars-deploy simulate --wrong`",
        "x.md:12: `mars-deploy graph --nope`",
        "x.md:12: `mars-deploy trim --x`",
        "x.md:13: `mars-deploy simulate --bogus`",
        "x.md:14: `mars-deploy fsil --missing`",
    ]


def test_every_argument_of_every_command_says_what_it_is():
    """The command reference has no empty 'meaning' cell: every argument of every command and
    sub-command carries a help text (mcap info's and evaluate's once had none)."""
    import argparse

    from sim_core.cli import build_parser

    missing = []

    def walk(parser: argparse.ArgumentParser, name: str) -> None:
        for a in parser._actions:
            if isinstance(a, argparse._SubParsersAction):
                for sub, p in a.choices.items():
                    walk(p, f"{name} {sub}")
            elif not isinstance(a, argparse._HelpAction) and not (a.help or "").strip():
                missing.append(f"{name} {'/'.join(a.option_strings) or a.dest}")

    walk(build_parser(), "mars-deploy")
    assert not missing, missing
