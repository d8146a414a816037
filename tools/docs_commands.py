"""The command-line reference of the docs, read from the ``mars-deploy`` parsers themselves.

``sim_core.cli.build_parser()`` holds every command, the plugin commands of the
``marsdeploy.commands`` entry points included; the reference walks its sub-parsers, so a command
or an option added there appears after ``python tools/docs_results.py --write`` with no change
here. Two blocks (rendered by ``docs_results``): ``commands``, an index of every command, and
``command-reference``, each command's usage and a table of its arguments.

``unknown_options`` checks the other direction: every ``--option`` the prose attributes to a
command exists in that command's parser (the attribution rule: ``option_mentions``).
"""

from __future__ import annotations

import argparse
import functools
import html
import re
import sys
from collections.abc import Iterator
from pathlib import Path

PROG = "mars-deploy"
# Columns the usage lines are wrapped at, fixed so that the docs do not depend on the terminal
# that regenerated them (argparse otherwise reads $COLUMNS); the project's line length.
USAGE_WIDTH = 100
# The packages whose parsers make up the command line; each must be imported from the checkout
# being documented, not from another installed copy.
PACKAGES = ("sim_core", "marsdeploy_tools", "marsdeploy_ros")


@functools.cache
def command_parser() -> argparse.ArgumentParser:
    """``mars-deploy``'s parser, every plugin loaded (a plugin that fails to load is an error:
    its commands would silently vanish from the docs). Builds parsers only: starts nothing."""
    from importlib.metadata import entry_points

    from sim_core import cli

    root = Path(__file__).resolve().parents[1]
    parser = cli.build_parser()
    names = {name for name, _, _ in commands(parser)}
    for ep in entry_points(group=cli.PLUGIN_GROUP):
        if f"{PROG} {ep.name}" not in names:
            raise RuntimeError(f"command '{ep.name}' ({ep.value}) did not load; see the warning")
    for pkg in PACKAGES:
        mod = sys.modules.get(pkg)
        where = Path(mod.__file__).resolve() if mod is not None and mod.__file__ else None
        if where is not None and root not in where.parents:
            raise RuntimeError(f"{pkg} is imported from {where.parent}, not from {root}")
    return parser


def _subparsers(p: argparse.ArgumentParser) -> argparse._SubParsersAction | None:
    return next((a for a in p._actions if isinstance(a, argparse._SubParsersAction)), None)


def commands(
    parser: argparse.ArgumentParser, name: str = PROG
) -> Iterator[tuple[str, argparse.ArgumentParser, str]]:
    """(full name, parser, one-line help) of every command under ``parser``, depth first, in the
    order they were added; an alias is not listed twice."""
    sub = _subparsers(parser)
    if sub is None:
        return
    for choice in sub._choices_actions:  # one per command, whatever its aliases
        child = sub.choices[choice.dest]
        full = f"{name} {choice.dest}"
        yield full, child, choice.help or ""
        yield from commands(child, full)


def anchor(full_name: str) -> str:
    """GitHub's anchor of the reference heading of a command."""
    return re.sub(r"[^\w\- ]", "", full_name.lower()).replace(" ", "-")


def _formatter(p: argparse.ArgumentParser) -> argparse.HelpFormatter:
    return p.formatter_class(prog=p.prog, width=USAGE_WIDTH)


def usage(p: argparse.ArgumentParser) -> str:
    """argparse's usage of ``p``, wrapped at ``USAGE_WIDTH``, without the 'usage: ' prefix."""
    f = _formatter(p)
    f.add_usage(p.usage, p._actions, p._mutually_exclusive_groups, prefix="")
    return f.format_help().strip("\n")


def _cell(text: str) -> str:
    """Text for a table cell: one line, pipes escaped, no HTML or emphasis by accident."""
    text = html.escape(" ".join(text.split()), quote=False)
    return text.replace("|", "\\|").replace("*", "\\*")


def _sentence(text: str) -> str:
    """A one-line help as a sentence of its own: capital first, full stop last."""
    text = _cell(text)
    return text[:1].upper() + text[1:] + ("" if text.endswith((".", "!", "?")) else ".")


def _code(text: str) -> str:
    return "`" + text.replace("|", "\\|") + "`" if text else "-"


def _default(a: argparse.Action) -> str:
    if a.required:
        return "required"
    d = a.default
    if a.nargs == 0 or d is None or d is argparse.SUPPRESS or d == []:
        return "-"
    return _code(" ".join(map(str, d)) if isinstance(d, list | tuple) else str(d))


def _rows(p: argparse.ArgumentParser, full_name: str) -> list[list[str]]:
    f = _formatter(p)
    rows = []
    for a in p._actions:
        if isinstance(a, argparse._HelpAction) or a.help is argparse.SUPPRESS:
            continue
        if isinstance(a, argparse._SubParsersAction):
            rows += [
                [f"[{c.dest}](#{anchor(f'{full_name} {c.dest}')})", "command", "-", _cell(c.help)]
                for c in a._choices_actions
            ]
            continue
        if a.option_strings:  # each spelling its own code span (-k, --filter)
            name = ", ".join(map(_code, a.option_strings))
            value = (
                "" if a.nargs == 0 else f._format_args(a, f._get_default_metavar_for_optional(a))
            )
        else:
            name = _code(a.metavar if isinstance(a.metavar, str) and not a.choices else a.dest)
            value = f._metavar_formatter(a, a.dest)(1)[0] if a.choices else ""
        help_text = f._expand_help(a) if a.help else ""
        rows.append([name, _code(value), _default(a), _cell(help_text)])
    return rows


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    """A Markdown table of already escaped cells."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows]) + "\n"


def command_index(parser: argparse.ArgumentParser | None = None) -> str:
    """A table of every command and sub-command, each linked to its reference entry."""
    parser = parser or command_parser()
    rows = [[f"[`{n}`](#{anchor(n)})", _cell(h)] for n, _, h in commands(parser)]
    return markdown_table(["command", "what it does"], rows)


def command_reference(parser: argparse.ArgumentParser | None = None) -> str:
    """Every command: a heading, its one-line help, its usage and a table of its arguments."""
    parser = parser or command_parser()
    out = []
    for full, p, help_text in commands(parser):
        level = "#" * (2 + full.count(" "))  # commands ###, their sub-commands ####
        out.append(f"{level} `{full}`\n\n" + (f"{_sentence(help_text)}\n\n" if help_text else ""))
        out.append(f"```\n{usage(p)}\n```\n\n")
        out.append(
            markdown_table(["argument", "value", "default", "meaning"], _rows(p, full)) + "\n"
        )
    return "".join(out).rstrip("\n") + "\n"


# ---- options mentioned in the prose ---------------------------------------------------------------
FENCE = re.compile(r"^[ \t]*```[^\n]*\n(.*?)^[ \t]*```", re.S | re.M)
SPAN = re.compile(r"(?<!`)`((?:[^`\n]|\n(?![ \t]*\n))+)`(?!`)")  # within one paragraph
OPTION = re.compile(r"(?<![\w-])--[A-Za-z][\w-]*")
SHELL_BREAK = re.compile(r"\s#|;|\s\|\|?\s|&&")  # a comment, a command list or a pipeline


def _resolve(
    words: list[str], parser: argparse.ArgumentParser
) -> tuple[str, argparse.ArgumentParser]:
    """The deepest command ``words`` name (a sub-parser for as long as the words match one)."""
    name, p = PROG, parser
    for w in words:
        sub = _subparsers(p)
        if sub is None or w not in sub.choices:
            break
        name, p = f"{name} {w}", sub.choices[w]
    return name, p


def _logical_lines(block: str, first: int) -> list[tuple[int, str]]:
    """(line number, text) of a fenced block's lines, each indented line or line after a
    trailing backslash joined to the line before (a command wrapped over several lines)."""
    out: list[tuple[int, str]] = []
    for i, line in enumerate(block.split("\n")):
        if out and (line[:1].isspace() or out[-1][1].endswith("\\")):
            out[-1] = (out[-1][0], out[-1][1].rstrip("\\") + " " + line)
        else:
            out.append((first + i, line))
    return out


def option_mentions(text: str, parser: argparse.ArgumentParser) -> list[tuple[int, str, str]]:
    """(line, command, option) of every ``--option`` a Markdown text attributes to a command.

    The rule: an option belongs to a command only where the text names the command before it:
    a code span that starts with ``mars-deploy CMD`` or with a bare command name
    (``simulate --json``, ``grid rescore DIR --set ...``); a line of a fenced block (with the
    indented lines that continue it), from ``mars-deploy CMD`` up to a shell comment, ``;``,
    ``|`` or ``&&``; a table row whose first
    cell is a code span naming a command, for every span of the row that starts with an option.
    Sub-commands are followed as deep as the words go (``mars-deploy mcap replay FILE --rate`` is
    ``mcap replay``'s). Anything else is not attributed: other programs' options
    (``colcon build --symlink-install``) and an option named on its own.
    """
    top = set(_subparsers(parser).choices)
    found: set[tuple[int, str, str]] = set()

    def take(line: int, words: str) -> None:
        toks = words.split()
        if toks and toks[0] == PROG:
            toks = toks[1:]
        if toks and toks[0] in top:
            cmd, _ = _resolve(toks, parser)
            found.update((line, cmd, o) for o in OPTION.findall(words))

    def line_of(offset: int) -> int:
        return text.count("\n", 0, offset) + 1

    prose = text
    for m in FENCE.finditer(text):
        for n, line in _logical_lines(m.group(1), line_of(m.start(1))):
            for seg in SHELL_BREAK.split(line):
                if f"{PROG} " in seg:
                    take(n, seg[seg.index(f"{PROG} ") :])
        blank = re.sub(r"[^\n]", " ", m.group(0))  # the fence out of the prose, lines kept
        prose = prose[: m.start()] + blank + prose[m.end() :]
    lines = prose.split("\n")
    for m in SPAN.finditer(prose):
        n = line_of(m.start())
        span = m.group(1)
        if span.split()[:1] and span.split()[0] in (top | {PROG}):
            take(n, span)
            continue
        row = lines[n - 1].strip()
        if span.startswith("--") and row.startswith("|"):
            head = SPAN.search(row.strip("|").split("|")[0])
            if head is not None:
                take(n, f"{head.group(1)} {span}")
    return sorted(found)


def unknown_options(
    texts: dict[str, str], parser: argparse.ArgumentParser | None = None
) -> list[str]:
    """'name:line: `command --option`' for every option mention (``option_mentions``) of the
    texts (by file name) that its command's parser does not have."""
    parser = parser or command_parser()
    bad = []
    for name, text in texts.items():
        for line, cmd, opt in option_mentions(text, parser):
            _, p = _resolve(cmd.split()[1:], parser)
            if opt not in p._option_string_actions:
                bad.append(f"{name}:{line}: `{cmd} {opt}`")
    return bad
