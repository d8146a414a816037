"""Closed loop versus fixed delays by Monte Carlo at the design F (docs/fsil.md, "Closed loop
versus fixed delay"), on each shipped preset.

    python tools/fsil_montecarlo.py [--samples 1000] [--workers 2] [--presets paper hardware]

The paper's four dispersions drawn jointly (normal, the configured means and sigmas; seed 11, the
draws of ``robustness.analysis.mc_jobs``), the same draws for every policy (common random
numbers, so differences are paired), at F = 0.7:

* ``dispersions``: the dispersions alone, sensors at their defaults (noise, bias, drift);
* ``dispersions_actuator_faults``: the same draws, each sample also with a release latency of
  10 ms, a uniform jitter of 0-20 ms, its own sensor seed, and one fault drawn with equal
  probability among none, the left encoder dropping out for the whole run, the right release
  late by 0.1 s, the left spring at 80 % of T_deploy.

Policies: the fixed sequencer at T_SR = 0.5, 0.6, ..., 1.2 s (1.0: the paper's design point),
the closed-loop sequencer (its defaults: a left wing seen short of its trigger is waited for,
never released into) and the same with ``fallback: timeout`` (the right wing at T_SL + 1 s
whatever the sensors say, the earlier policy: what the sensed fallback adds). The best fixed
T_SR is the one with the most successes on the dispersions-only campaign (chosen on the same
samples, which favours it). Each preset (``--presets``) is run as a whole, its own
configuration under the same draws. Writes docs/results/fsil_montecarlo.json and
docs/figures/fsil_closed_loop_vs_fixed.png.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT))

from results_io import write_results  # noqa: E402

from sim_core import load_config  # noqa: E402
from sim_core.interface.names import MARGIN_NAMES, SUCCESS  # noqa: E402
from sim_core.robustness.analysis import mc_jobs, wilson_interval  # noqa: E402
from sim_core.simulation import simulate  # noqa: E402

F = 0.7
SEED = 11
FIXED_T_SR = [0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2]
FAULTS = [
    {},
    {
        "faults.sensor.kind": "dropout",
        "faults.sensor.channel": "encoder_left",
        "faults.sensor.t_end_s": 10.0,
    },
    {"faults.release_right.kind": "late", "faults.release_right.late_s": 0.1},
    {"faults.release_left.kind": "weak_spring", "faults.release_left.spring_fraction": 0.8},
]
FAULT_NAMES = ["none", "left encoder dropout", "right release late 0.1 s", "left spring 80 %"]

_BASE = {}


POLICIES = {  # name -> the sequencer's settings (fixed ones: T_SR added per run)
    "closed_loop": {"flight_software.sequencer": "closed_loop"},
    "closed_loop_timeout": {
        "flight_software.sequencer": "closed_loop",
        "flight_software.closed_loop.fallback": "timeout",
    },
}
PAPER_T_SR = 1.0


def _run(task: tuple[str | None, str, float | None, dict]) -> dict:
    preset, policy, t_sr, over = task
    cfg = _BASE.get(preset)
    if cfg is None:
        cfg = _BASE[preset] = load_config(preset=preset)
    o = {"deployment.F": F, **over}
    if policy == "fixed":
        o["deployment.T_SR"] = t_sr
    else:
        o.update(POLICIES[policy])
    r = simulate(cfg.replace(**o))
    ev = r.evaluation
    rel = next((e.t for e in r.events if e.kind == "release" and e.wing == "right"), None)
    # what ended a run that did not succeed: its failure cause, or the limits a danger exceeded
    why = ev.failure_cause if ev.status == "failure" else None
    if ev.status == "danger":
        why = "danger: " + ", ".join(k for k, v in ev.margins.items() if v < 0)
    return {"status": ev.status, "margins": ev.margins, "t_right": rel, "why": why}


def _summary(rows: list[dict]) -> dict:
    n = len(rows)
    ok = np.array([r["status"] == SUCCESS for r in rows])
    lo, hi = wilson_interval(int(ok.sum()), n)
    m = {k: np.array([r["margins"][k] for r in rows], float) for k in MARGIN_NAMES}
    t_right = [r["t_right"] for r in rows if r["t_right"] is not None]
    why: dict[str, int] = {}
    for r in rows:
        if r["why"] is not None:
            why[r["why"]] = why.get(r["why"], 0) + 1
    return {
        "samples": n,
        "not_success": dict(sorted(why.items(), key=lambda kv: -kv[1])),
        "successes": int(ok.sum()),
        "p_success": float(ok.mean()),
        "ci_low": lo,
        "ci_high": hi,
        "margin_median": {k: float(np.nanmedian(v)) for k, v in m.items()},
        "margin_p05": {k: float(np.nanpercentile(v, 5)) for k, v in m.items()},
        "t_right_median": float(np.median(t_right)) if t_right else None,
        "t_right_p05_p95": [float(np.percentile(t_right, 5)), float(np.percentile(t_right, 95))]
        if t_right
        else None,
    }


def _paired(a: list[dict], b: list[dict]) -> dict:
    """P(success a) - P(success b) on the same samples, with a 95 % normal interval of the paired
    differences."""
    d = np.array(
        [(x["status"] == SUCCESS) - (y["status"] == SUCCESS) for x, y in zip(a, b, strict=True)],
        float,
    )
    half = 1.959963984540054 * d.std(ddof=1) / math.sqrt(len(d))
    return {
        "difference": float(d.mean()),
        "ci_low": float(d.mean() - half),
        "ci_high": float(d.mean() + half),
        "only_first": int((d > 0).sum()),
        "only_second": int((d < 0).sum()),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--presets", nargs="+", default=["paper", "hardware"])
    args = ap.parse_args()
    res = {
        "F": F,
        "seed": SEED,
        "samples": args.samples,
        "fixed_T_SR": FIXED_T_SR,
        "paper_T_SR": PAPER_T_SR,
        "policies": POLICIES,
        "faults": FAULT_NAMES,
        "workers": args.workers,
        "presets": {},
    }
    for preset in args.presets:
        res["presets"][preset] = _preset(preset, args)
    write_results("docs/results/fsil_montecarlo.json", "tools/fsil_montecarlo.py", res)
    _figure(res)
    return 0


def _preset(preset: str, args) -> dict:
    cfg = load_config(preset=preset)
    draws = [j.inputs for j in mc_jobs(cfg, F, 1.0, args.samples, True, SEED)]
    rng = np.random.default_rng([SEED, 99])
    fault_idx = rng.integers(0, len(FAULTS), args.samples)
    campaigns = {
        "dispersions": [dict(d) for d in draws],
        "dispersions_actuator_faults": [
            {
                **d,
                "actuators.latency_s": 0.01,
                "actuators.jitter_s": 0.02,
                "sensors.seed": k + 1,
                **FAULTS[fault_idx[k]],
            }
            for k, d in enumerate(draws)
        ],
    }
    policies = [("fixed", t) for t in FIXED_T_SR] + [(p, None) for p in POLICIES]
    tasks = [(c, p, t, i) for c in campaigns for p, t in policies for i in range(args.samples)]
    t0 = time.perf_counter()
    with mp.Pool(args.workers) as pool:
        out = pool.map(
            _run, [(preset, p, t, campaigns[c][i]) for c, p, t, i in tasks], chunksize=20
        )
    wall = time.perf_counter() - t0
    rows: dict[str, dict[str, list]] = {c: {} for c in campaigns}
    for (c, p, t, _), r in zip(tasks, out, strict=True):
        rows[c].setdefault(p if t is None else f"fixed_T_SR={t:g}", []).append(r)
    best = max(
        FIXED_T_SR, key=lambda t: _summary(rows["dispersions"][f"fixed_T_SR={t:g}"])["successes"]
    )
    res = {
        "closed_loop": cfg.flight_software.closed_loop.__dict__,
        "runs": len(tasks),
        "wall_s": wall,
        "best_fixed_T_SR": best,
        "campaigns": {},
    }
    paper = f"fixed_T_SR={PAPER_T_SR:g}"
    for c in campaigns:
        summ = {name: _summary(r) for name, r in rows[c].items()}
        res["campaigns"][c] = {
            "policies": summ,
            "closed_loop_minus_best_fixed": _paired(
                rows[c]["closed_loop"], rows[c][f"fixed_T_SR={best:g}"]
            ),
            "closed_loop_minus_paper_fixed": _paired(rows[c]["closed_loop"], rows[c][paper]),
            "closed_loop_minus_timeout_fallback": _paired(
                rows[c]["closed_loop"], rows[c]["closed_loop_timeout"]
            ),
        }
        if c == "dispersions_actuator_faults":
            per = {}
            for fi, fname in enumerate(FAULT_NAMES):
                idx = [k for k in range(args.samples) if fault_idx[k] == fi]
                per[fname] = {
                    "closed_loop": _summary([rows[c]["closed_loop"][k] for k in idx]),
                    "best_fixed": _summary([rows[c][f"fixed_T_SR={best:g}"][k] for k in idx]),
                }
            res["campaigns"][c]["per_fault"] = per
    for c in campaigns:
        pol = res["campaigns"][c]["policies"]
        cl, fx = pol["closed_loop"], pol[paper]
        print(
            f"{preset}, {c}: closed loop {cl['p_success']:.3f} [{cl['ci_low']:.3f}, "
            f"{cl['ci_high']:.3f}], fixed T_SR={PAPER_T_SR:g} {fx['p_success']:.3f} "
            f"[{fx['ci_low']:.3f}, {fx['ci_high']:.3f}], best fixed T_SR={best:g}",
            flush=True,
        )
    print(f"{preset}: {len(tasks)} runs in {wall:.0f} s on {args.workers} workers", flush=True)
    return res


def _figure(res: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    presets = list(res["presets"])
    fig, axes = plt.subplots(
        len(presets), 2, figsize=(12, 3.6 * len(presets)), sharey=True, squeeze=False
    )
    labels = [f"{t:g}" for t in res["fixed_T_SR"]] + ["closed\nloop", "closed,\ntimeout"]
    titles = {
        "dispersions": "dispersions",
        "dispersions_actuator_faults": "dispersions + latency, jitter, faults",
    }
    for row, preset in zip(axes, presets, strict=True):
        for ax, (c, title) in zip(row, titles.items(), strict=True):
            pol = res["presets"][preset]["campaigns"][c]["policies"]
            keys = [f"fixed_T_SR={t:g}" for t in res["fixed_T_SR"]] + list(res["policies"])
            p = np.array([pol[k]["p_success"] for k in keys])
            lo = p - np.array([pol[k]["ci_low"] for k in keys])
            hi = np.array([pol[k]["ci_high"] for k in keys]) - p
            colours = ["tab:blue"] * len(res["fixed_T_SR"]) + ["tab:orange", "tab:gray"]
            ax.bar(range(len(keys)), p, yerr=[lo, hi], color=colours, capsize=3)
            ax.set_xticks(range(len(keys)), labels)
            ax.set_xlabel("fixed T_SR, s")
            ax.set_title(f"{preset}: {title} ({res['samples']} samples, F = {res['F']:g})")
            ax.grid(axis="y", alpha=0.3)
        row[0].set_ylabel("P(success), 95 % Wilson")
    fig.tight_layout()
    out = ROOT / "docs" / "figures" / "fsil_closed_loop_vs_fixed.png"
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    raise SystemExit(main())
