"""The results store: one SQLite file that survives interruption.

Every finished simulation is committed as soon as its batch returns, so Ctrl-C or a killed process
loses only runs still in flight, and running the same command again computes only what is missing.
The store is bound to one configuration: its hash (config tree, aerodynamic table contents,
the model's source code) is written on creation, and adding runs to it under another configuration
is refused. Reading it (reports, re-scoring, the viewer: :meth:`Store.open_existing`) takes the
configuration it was made with; evaluation-only keys added since (``evaluation.*``, ``limits.*``)
take their defaults, and a store of another version of the model's code is read as stored.
A store made before a column existed gets it on opening, empty for its old rows (schema 1 had no
``failure_cause``, ``lock_slack_s``, ``wing_end``: those runs' causes read "unknown").

Schema (``results.sqlite``)::

    meta(key TEXT PRIMARY KEY, value TEXT)   -- schema_version, config_hash, config (JSON, the
                                             -- hashed tree), config_full (JSON), source_dir,
                                             -- grid (JSON: F and T_SR values of the last grid)
    runs(run_key TEXT PRIMARY KEY,           -- e.g. "sens|F=0.7|T_SR=1|gust|+1"
         kind TEXT,                          -- "sens" (sensitivity method) or "mc" (Monte Carlo)
         F REAL, T_SR REAL,                  -- design variables (-, s)
         dispersion TEXT,                    -- "nominal", a dispersion name, or "joint"
         side INTEGER,                       -- sens: 0 nominal, +1 / -1 perturbed; mc: sample no.
         seed INTEGER,                       -- mc: the seed; sens: NULL
         inputs TEXT,                        -- JSON {config key: value} applied to the run
         status TEXT, failure_reason TEXT,   -- success / danger / failure and why
         failure_cause TEXT,                 -- a failure's cause (interface.names.FAILURE_CAUSES)
         lock_slack_s REAL,                  -- s, end time - last lock time; NULL: a wing unlocked
         wing_end TEXT,                      -- JSON: each wing's angle and rate at the end
         m_load_factor REAL, m_hinge_moment REAL, m_wing_bending REAL,  -- margins (Eq. 13)
         lock_right REAL, lock_left REAL,    -- s, NULL if not locked
         extrema TEXT,                       -- JSON of the evaluation's extrema
         wall_time REAL,                     -- s
         finished_at TEXT)                   -- UTC ISO time
"""

from __future__ import annotations

import hashlib
import json
import math
import sqlite3
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..config import Config, ConfigError, default_yaml_text, from_dict, load_yaml

SCHEMA_VERSION = "2"
FILENAME = "results.sqlite"

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS runs (
    run_key TEXT PRIMARY KEY,
    kind TEXT NOT NULL,
    F REAL NOT NULL,
    T_SR REAL NOT NULL,
    dispersion TEXT NOT NULL,
    side INTEGER NOT NULL,
    seed INTEGER,
    inputs TEXT NOT NULL,
    status TEXT NOT NULL,
    failure_reason TEXT,
    failure_cause TEXT,
    lock_slack_s REAL,
    wing_end TEXT,
    m_load_factor REAL,
    m_hinge_moment REAL,
    m_wing_bending REAL,
    lock_right REAL,
    lock_left REAL,
    extrema TEXT,
    wall_time REAL,
    finished_at TEXT
);
"""

COLUMNS = (
    "run_key",
    "kind",
    "F",
    "T_SR",
    "dispersion",
    "side",
    "seed",
    "inputs",
    "status",
    "failure_reason",
    "failure_cause",
    "lock_slack_s",
    "wing_end",
    "m_load_factor",
    "m_hinge_moment",
    "m_wing_bending",
    "lock_right",
    "lock_left",
    "extrema",
    "wall_time",
    "finished_at",
)


# columns added after schema 1, with their SQLite types: an older store gets them on opening
ADDED_COLUMNS = {"failure_cause": "TEXT", "lock_slack_s": "REAL", "wing_end": "TEXT"}

EVALUATION_ONLY = ("evaluation.", "limits.", "robustness.sigma_target")  # not in the hash


class StoreError(ConfigError):
    """The store cannot be used with this configuration (exit 2)."""


@dataclass(frozen=True)
class RunRecord:
    """One finished simulation as stored."""

    run_key: str
    kind: str
    F: float
    T_SR: float
    dispersion: str
    side: int
    seed: int | None
    inputs: dict[str, float]
    status: str
    failure_reason: str | None
    margins: dict[str, float]
    lock_time: dict[str, float | None]
    extrema: dict[str, Any]
    wall_time: float
    failure_cause: str | None = None  # a failure's cause; None: no failure, or not recorded
    lock_slack_s: float | None = None  # s; None: a wing never locked, or not recorded
    wing_end: dict[str, dict] = field(default_factory=dict)  # Evaluation.wing_end

    def row(self) -> tuple:
        return (
            self.run_key,
            self.kind,
            self.F,
            self.T_SR,
            self.dispersion,
            self.side,
            self.seed,
            json.dumps(self.inputs, sort_keys=True),
            self.status,
            self.failure_reason,
            self.failure_cause,
            self.lock_slack_s,
            json.dumps(self.wing_end, sort_keys=True),
            self.margins["load_factor"],
            self.margins["hinge_moment"],
            self.margins["wing_bending"],
            self.lock_time["right"],
            self.lock_time["left"],
            json.dumps(self.extrema, sort_keys=True),
            self.wall_time,
            time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        )

    @classmethod
    def from_row(cls, r: sqlite3.Row) -> RunRecord:
        """The record of a row. A margin is NaN when the run has none (a failure): SQLite stores
        a NaN as NULL, read back here as NaN, never as None."""
        return cls(
            run_key=r["run_key"],
            kind=r["kind"],
            F=r["F"],
            T_SR=r["T_SR"],
            dispersion=r["dispersion"],
            side=r["side"],
            seed=r["seed"],
            inputs=json.loads(r["inputs"]),
            status=r["status"],
            failure_reason=r["failure_reason"],
            margins={
                "load_factor": _margin(r["m_load_factor"]),
                "hinge_moment": _margin(r["m_hinge_moment"]),
                "wing_bending": _margin(r["m_wing_bending"]),
            },
            lock_time={"right": r["lock_right"], "left": r["lock_left"]},
            extrema=json.loads(r["extrema"] or "{}"),
            wall_time=r["wall_time"],
            failure_cause=r["failure_cause"],
            lock_slack_s=r["lock_slack_s"],
            wing_end=json.loads(r["wing_end"] or "{}"),
        )


def _margin(value: float | None) -> float:
    return math.nan if value is None else float(value)


def config_fingerprint(cfg: Config) -> tuple[str, dict[str, Any]]:
    """(hash, tree) of everything that determines a run's result except F and T_SR: the config
    tree, the aerodynamic table's contents and the model's source code."""
    from .. import __version__

    tree = cfg.to_dict()
    tree["deployment"] = {k: v for k, v in tree["deployment"].items() if k not in ("F", "T_SR")}
    tree.pop("output")  # sampling of written time series only
    tree.pop("evaluation")  # evaluation-only: a store is re-scored with other values
    tree.pop("limits")
    tree["robustness"] = {k: v for k, v in tree["robustness"].items() if k != "sigma_target"}
    table = Path(cfg.table_path()).read_bytes()
    h = hashlib.sha256()
    h.update(json.dumps(tree, sort_keys=True).encode())
    h.update(hashlib.sha256(table).digest())
    h.update(__version__.encode())
    for path in sorted(Path(__file__).resolve().parents[1].glob("*.py")):  # the model's code
        if path.name not in ("cli.py", "__init__.py"):
            h.update(path.read_bytes())
    return h.hexdigest()[:20], tree


def _diff(a: Any, b: Any, path: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += _diff(a.get(k), b.get(k), f"{path}{k}.")
        return out
    return [] if a == b else [path.rstrip(".")]


def _with_added_evaluation_keys(tree: dict[str, Any]) -> dict[str, Any]:
    """A stored configuration tree with the evaluation-only keys (EVALUATION_ONLY) it lacks taken
    from the shipped defaults: keys added since the store was made, which change no run."""
    defaults = load_yaml(default_yaml_text())
    for prefix in EVALUATION_ONLY:
        *parents, last = prefix.rstrip(".").split(".")
        src, dst = defaults, tree
        for part in parents:
            src, dst = src[part], dst.setdefault(part, {})
        dst[last] = _filled(src[last], dst[last]) if last in dst else src[last]
    return tree


def _filled(default: Any, stored: Any) -> Any:
    if not (isinstance(default, dict) and isinstance(stored, dict)):
        return stored
    return {**default, **{k: _filled(default.get(k), v) for k, v in stored.items()}}


class Store:
    """A results store in directory ``out`` (created if needed). Runs are added only under the
    configuration it was made with (the hash); ``for_reading`` (:meth:`open_existing`) opens it
    with its own configuration, whatever version of the model's code made it
    (``model_differs`` says whether another did)."""

    def __init__(self, out: str | Path, cfg: Config, *, for_reading: bool = False):
        self.dir = Path(out)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.path = self.dir / FILENAME
        self.cfg = cfg
        self.hash, tree = config_fingerprint(cfg)
        self.db = sqlite3.connect(self.path, timeout=30)
        self.db.row_factory = sqlite3.Row
        try:
            self.db.execute("PRAGMA journal_mode=WAL")
            self.db.execute("PRAGMA synchronous=NORMAL")
            self.db.executescript(_SCHEMA)
            meta = self.meta()
        except sqlite3.DatabaseError as exc:
            self.db.close()
            raise StoreError(
                f"--out: '{self.path}' is not a results store ({exc}); give another --out "
                "directory or remove the file"
            ) from None
        if "config_hash" not in meta:
            with self.db:
                self.set_meta("schema_version", SCHEMA_VERSION)
                self.set_meta("config_hash", self.hash)
                self.set_meta("config", json.dumps(tree, sort_keys=True))
                self.set_meta("config_full", json.dumps(cfg.to_dict(), sort_keys=True))
                self.set_meta("source_dir", cfg.source_dir)
        elif meta["config_hash"] != self.hash and not for_reading:
            differs = _diff(json.loads(meta["config"]), tree) or [
                "the aerodynamic table or version"
            ]
            self.db.close()
            raise StoreError(
                f"store '{self.path}' holds results of a different configuration (differs at: "
                f"{', '.join(differs[:6])}); use another --out directory"
            )
        self.model_differs = self.meta()["config_hash"] != self.hash
        self._migrate()

    def _migrate(self) -> None:
        """Add the columns a store made before them lacks (ADDED_COLUMNS; NULL in its rows)."""
        have = {r["name"] for r in self.db.execute("PRAGMA table_info(runs)")}
        missing = [(c, t) for c, t in ADDED_COLUMNS.items() if c not in have]
        if not missing and self.meta().get("schema_version") == SCHEMA_VERSION:
            return
        with self.db:
            for column, sql_type in missing:
                self.db.execute(f"ALTER TABLE runs ADD COLUMN {column} {sql_type}")
            self.set_meta("schema_version", SCHEMA_VERSION)

    @classmethod
    def open_existing(cls, out: str | Path, overrides: dict[str, Any] | None = None) -> Store:
        """Open an existing store for reading (reports, re-scoring, the viewer) with the
        configuration it was made with (evaluation-only keys added since at their defaults),
        changed only in evaluation-only keys (``overrides``: evaluation.*, limits.*,
        robustness.sigma_target), which re-score its runs without simulating them again."""
        bad = [k for k in (overrides or {}) if not k.startswith(EVALUATION_ONLY)]
        if bad:
            raise StoreError(
                f"--set {bad[0]}: a stored grid can only be re-scored in evaluation-"
                f"only keys ({', '.join(EVALUATION_ONLY)}); '{bad[0]}' changes the "
                "simulations: run a new grid"
            )
        path = Path(out) / FILENAME
        if not path.is_file():
            raise StoreError(f"no results store at '{path}'")
        try:
            db = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=30)
            meta = dict(db.execute("SELECT key, value FROM meta").fetchall())
            db.close()
            tree = _with_added_evaluation_keys(json.loads(meta["config_full"]))
            cfg = from_dict(tree, meta.get("source_dir", ""))
        except (sqlite3.DatabaseError, KeyError, ValueError) as exc:
            raise StoreError(f"'{path}' is not a results store of this version: {exc}") from None
        if overrides:
            cfg = cfg.replace(**overrides)
        return cls(out, cfg, for_reading=True)

    def meta(self) -> dict[str, str]:
        return {r["key"]: r["value"] for r in self.db.execute("SELECT key, value FROM meta")}

    def set_meta(self, key: str, value: str) -> None:
        self.db.execute("INSERT OR REPLACE INTO meta(key, value) VALUES (?, ?)", (key, value))

    def done_keys(self) -> set[str]:
        return {r[0] for r in self.db.execute("SELECT run_key FROM runs")}

    def add(self, records: list[RunRecord]) -> None:
        """Commit a batch of finished runs (one transaction)."""
        marks = ",".join("?" * len(COLUMNS))
        with self.db:
            self.db.executemany(
                f"INSERT OR REPLACE INTO runs({','.join(COLUMNS)}) VALUES ({marks})",
                [r.row() for r in records],
            )

    def records(self, kind: str | None = None) -> list[RunRecord]:
        q = "SELECT * FROM runs" + (" WHERE kind = ?" if kind else "") + " ORDER BY run_key"
        return [RunRecord.from_row(r) for r in self.db.execute(q, (kind,) if kind else ())]

    def close(self) -> None:
        self.db.close()
