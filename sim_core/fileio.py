"""Writing result files so that a reader never sees half of one (temporary name, then rename)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_files_atomically(out: str | Path, files: dict[str, str]) -> None:
    """Write every text file into ``out`` under a temporary name, then rename them all; each
    file gets the mode a plain open would give it (0666 less the umask; mkstemp's own is
    0600)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    mode = 0o666 & ~_umask()
    tmp = []
    try:
        for name, text in files.items():
            fd, path = tempfile.mkstemp(prefix=f".{name}.", dir=out)
            tmp.append((path, out / name))
            try:
                with os.fdopen(fd, "w", newline="") as fh:
                    fh.write(text)
                    os.fchmod(fh.fileno(), mode)
            except OSError as exc:  # a full disk, say: name the file being written
                if exc.filename is None:
                    exc.filename = str(out / name)
                raise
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


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _probe_writable(directory: Path, option: str, shown: Path) -> None:
    """ConfigError naming ``option`` unless a file can be created in ``directory`` (tried with a
    temporary file that is removed at once: catches read-only and virtual file systems such as
    /proc and /sys, where even root cannot create files)."""
    from .config import ConfigError

    try:
        with tempfile.TemporaryFile(dir=directory):
            pass
    except OSError as exc:
        raise ConfigError(
            f"{option}: cannot write under '{directory}' for '{shown}': {exc.strerror}"
        ) from None


def check_output_file(path: str | Path, option: str, parents: bool = False) -> Path:
    """An output file option (``--mcap``, ``--junit``, ``--save``, ...), checked before any work:
    its directory exists and takes files (``parents``: or can be made under the nearest existing
    ancestor, as pytest's --junitxml does; the writer makes it), and the path is not a directory
    or another non-regular file (an existing regular file is replaced atomically when written).
    ConfigError (exit 2) naming ``option`` otherwise. Nothing is created here. Returns the path,
    resolved."""
    from .config import ConfigError

    p = Path(path).expanduser()
    if str(path).strip() == "":
        raise ConfigError(f"{option}: empty path")
    if p.is_dir():
        raise ConfigError(f"{option}: '{path}' is a directory, not a file")
    if p.exists() and not p.is_file():
        raise ConfigError(f"{option}: '{path}' exists and is not a regular file")
    parent = p.resolve().parent
    if parents:
        base = _nearest_existing(parent)
        if not base.is_dir():
            raise ConfigError(f"{option}: '{base}' is not a directory, so '{path}' cannot be made")
        parent = base
    elif not parent.is_dir():
        raise ConfigError(f"{option}: directory '{p.parent}' does not exist")
    _probe_writable(parent, option, p)
    return p.resolve()


def check_output_dir(path: str | Path, option: str) -> Path:
    """An output directory option (``--out``, ``--logs``, ``--record DIR``, ...), checked before
    any work: an existing directory that takes files, or a path whose nearest existing ancestor is
    a directory that takes files (it is created when written). ConfigError (exit 2) naming
    ``option`` otherwise. Nothing is created here. Returns the path, resolved."""
    from .config import ConfigError

    p = Path(path).expanduser()
    if str(path).strip() == "":
        raise ConfigError(f"{option}: empty path")
    if p.exists() and not p.is_dir():
        raise ConfigError(f"{option}: '{path}' exists and is not a directory")
    base = _nearest_existing(p.resolve())
    if not base.is_dir():
        raise ConfigError(f"{option}: '{base}' is not a directory, so '{path}' cannot be made")
    _probe_writable(base, option, p)
    return p.resolve()
