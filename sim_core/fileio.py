"""Writing result files so that a reader never sees half of one (temporary name, then rename)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def write_files_atomically(out: str | Path, files: dict[str, str]) -> None:
    """Write every text file into ``out`` under a temporary name, then rename them all."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = []
    try:
        for name, text in files.items():
            fd, path = tempfile.mkstemp(prefix=f".{name}.", dir=out)
            with os.fdopen(fd, "w", newline="") as fh:
                fh.write(text)
            tmp.append((path, out / name))
        for path, final in tmp:
            os.replace(path, final)
    finally:
        for path, _ in tmp:
            if os.path.exists(path):
                os.unlink(path)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write one text file atomically."""
    path = Path(path)
    write_files_atomically(path.parent, {path.name: text})
