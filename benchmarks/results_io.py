"""Where benchmark and study results go: one JSON file each, with what produced them.

Every figure the docs quote is rendered from one of these files by
``tools/docs_results.py`` (and ``tests/test_docs.py`` checks that they agree), so a number in the
docs always has a script and a results file behind it.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import subprocess
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def provenance(script: str) -> dict:
    """The script, the commit and the machine behind a results file."""
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=ROOT,
            text=True,
            capture_output=True,
            timeout=10,
        ).stdout.strip()
        dirty = bool(
            subprocess.run(
                ["git", "status", "--porcelain", "sim_core", "ros2_ws", "tools"],
                cwd=ROOT,
                text=True,
                capture_output=True,
                timeout=10,
            ).stdout.strip()
        )
    except (OSError, subprocess.SubprocessError):
        commit, dirty = "", False
    return {
        "script": script,
        "commit": commit + ("+changes" if dirty else ""),
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d"),
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
    }


def write_results(path: str | Path, script: str, data: dict) -> Path:
    """Write ``data`` with its provenance to ``path`` (relative to the project root)."""
    p = ROOT / path
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps({"provenance": provenance(script), **data}, indent=2) + "\n")
    return p


def timed(cmd: list[str]) -> float:
    """Wall time of one whole command, s (its output captured; a non-zero exit raises)."""
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t0
