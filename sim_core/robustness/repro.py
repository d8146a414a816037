"""From a stored analysis run to the scenario that repeats it (``grid scenario``,
``montecarlo scenario``; docs/fsil.md, "From the analysis to the loop").

A stored run is defined by its store's configuration, its design point (F, T_SR) and its inputs
(each dispersion's config key and value). Its scenario carries exactly those: every key where the
store's configuration differs from the defaults (a seed, a fault, a calibration), then F, T_SR
and the inputs, each value as stored (YAML floats round-trip exactly), so ``simulate --scenario``
and ``fsil`` run the very configuration the analysis ran, and expect the verdict it gave.
"""

from __future__ import annotations

import math
from typing import Any

from ..config import ConfigError, dump_yaml, load_config
from ..scenario import flatten_keys
from .store import RunRecord, Store


def config_changes(store: Store) -> dict[str, Any]:
    """The dotted keys where the store's configuration differs from the shipped defaults."""
    mine, base = flatten_keys(store.cfg.to_dict()), flatten_keys(load_config().to_dict())
    return {k: v for k, v in mine.items() if base.get(k, object()) != v}


def _same(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=0.0, abs_tol=1e-12)


def _side_text(store: Store, rec: RunRecord) -> str:
    cfg = store.cfg
    if rec.kind == "mc":
        which = "all dispersions" if rec.dispersion == "joint" else rec.dispersion
        return f"Monte Carlo sample {rec.side} of {which}, seed {rec.seed}"
    if rec.dispersion == "nominal":
        return "the nominal run (every dispersion at its mean)"
    k = rec.side * cfg.robustness.step_sigma
    return f"{rec.dispersion} at its mean {k:+g} sigma (the finite difference's {rec.side:+d} side)"


def run_scenario(store: Store, rec: RunRecord) -> dict[str, Any]:
    """The scenario mapping that repeats the stored run ``rec`` and expects its status."""
    name = (
        f"grid_F{rec.F:g}_T_SR{rec.T_SR:g}_{rec.dispersion}"
        + ("" if rec.dispersion == "nominal" else f"{rec.side:+d}")
        if rec.kind == "sens"
        else f"mc_F{rec.F:g}_T_SR{rec.T_SR:g}_{rec.dispersion}_seed{rec.seed}_{rec.side}"
    )
    margins = ", ".join(f"{k} {v:+.4g}" for k, v in rec.margins.items() if v is not None)
    why = rec.failure_reason or margins
    config = {
        **config_changes(store),
        "deployment.F": rec.F,
        "deployment.T_SR": rec.T_SR,
        **rec.inputs,
    }
    return {
        "name": name,
        "description": (
            f"{_side_text(store, rec)}, at F = {rec.F:g}, T_SR = {rec.T_SR:g} s: run "
            f"'{rec.run_key}' of {store.path}, {rec.status}" + (f" ({why})" if why else "")
        ),
        "config": config,
        "expect": {"status": rec.status},
        "tags": ["grid" if rec.kind == "sens" else "montecarlo", rec.status],
    }


def scenario_yaml(store: Store, rec: RunRecord) -> str:
    """The scenario file of a stored run, with a header saying where it came from."""
    head = (
        f"# written by mars-deploy from run '{rec.run_key}' of {store.path}\n"
        "# offline: mars-deploy simulate --scenario FILE; through the graph: mars-deploy fsil "
        "FILE (or graph --scenario FILE)\n"
    )
    return head + dump_yaml(run_scenario(store, rec), sort_keys=False, width=100)


def _choices(recs: list[RunRecord], what) -> str:
    return ", ".join(sorted({what(r) for r in recs}))


def find_grid_run(
    store: Store, F: float, T_SR: float, dispersion: str | None = None, side: int = 0
) -> RunRecord:
    """The sensitivity run at (F, T_SR): the nominal one, or ``dispersion`` on ``side`` (+1 or
    -1). ConfigError saying what the store holds when there is none."""
    sens = store.records("sens")
    if not sens:
        raise ConfigError(f"store '{store.path}' holds no grid runs")
    at = [r for r in sens if _same(r.F, F) and _same(r.T_SR, T_SR)]
    if not at:
        raise ConfigError(
            f"store '{store.path}' has no grid point F = {F:g}, T_SR = {T_SR:g} s (its F: "
            f"{_choices(sens, lambda r: f'{r.F:g}')}; its T_SR: "
            f"{_choices(sens, lambda r: f'{r.T_SR:g}')})"
        )
    want = "nominal" if dispersion is None else dispersion
    hit = [r for r in at if r.dispersion == want and (want == "nominal" or r.side == side)]
    if not hit:
        raise ConfigError(
            f"--dispersion: the point F = {F:g}, T_SR = {T_SR:g} s has no run "
            f"{want}{'' if want == 'nominal' else f'={side:+d}'} (it has: "
            f"{_choices(at, _sens_label)})"
        )
    return hit[0]


def _sens_label(r: RunRecord) -> str:
    return r.dispersion if r.dispersion == "nominal" else f"{r.dispersion}={r.side:+d}"


def parse_dispersion(text: str | None, store: Store) -> tuple[str | None, int]:
    """``--dispersion NAME=+1`` (or -1) -> (NAME, side); None -> the nominal run."""
    if text is None:
        return None, 0
    name, sep, side = text.partition("=")
    names = [n for n, _ in store.cfg.dispersions.items()]
    if name not in names:
        raise ConfigError(
            f"--dispersion {text!r}: no dispersion {name!r} (the store's: {', '.join(names)})"
        )
    if not sep or side.strip() not in ("+1", "1", "-1"):
        raise ConfigError(f"--dispersion {text!r}: give NAME=+1 or NAME=-1 (the side of its step)")
    return name, -1 if side.strip() == "-1" else 1


def find_mc_run(
    store: Store,
    sample: int,
    F: float | None = None,
    T_SR: float | None = None,
    dispersion: str | None = None,
    seed: int | None = None,
) -> RunRecord:
    """The Monte Carlo sample ``sample`` (0-based), narrowed by F, T_SR, the dispersion
    ("joint" or a name) and the seed when the store holds several. ConfigError saying what to
    narrow by, or what the store holds, otherwise."""
    mc = store.records("mc")
    if not mc:
        raise ConfigError(f"store '{store.path}' holds no Monte Carlo runs")
    pick = [
        r
        for r in mc
        if (F is None or _same(r.F, F))
        and (T_SR is None or _same(r.T_SR, T_SR))
        and (dispersion is None or r.dispersion == dispersion)
        and (seed is None or r.seed == seed)
    ]

    def listed(recs: list[RunRecord]) -> str:
        series = sorted({(r.F, r.T_SR, r.dispersion, r.seed) for r in recs})
        return "; ".join(
            f"--F {a:g} --t-sr {b:g} --dispersion {d} --seed {s}" for a, b, d, s in series
        )

    series = sorted({(r.F, r.T_SR, r.dispersion, r.seed) for r in pick})
    labels = listed(pick)
    if not series:
        raise ConfigError(
            f"store '{store.path}' has no Monte Carlo runs of that choice (it has: {listed(mc)})"
        )
    if len(series) > 1:
        raise ConfigError(
            f"store '{store.path}' holds {len(series)} Monte Carlo series; choose one with "
            f"--F, --t-sr, --dispersion, --seed ({labels})"
        )
    hit = [r for r in pick if r.side == sample]
    if not hit:
        n = len(pick)
        raise ConfigError(f"--sample {sample}: the series has samples 0..{n - 1}")
    return hit[0]
