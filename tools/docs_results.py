"""The figures the docs quote, rendered from the results files the scripts write.

A Markdown file (README.md, docs/*.md) holds generated blocks::

    <!-- results:NAME -->
    ...rendered text...
    <!-- /results:NAME -->

Each NAME has one renderer below, reading one results file (written by a benchmark or a study
script, ``make bench`` / ``make results``), or, for ``config``, the configuration's declarations
(``sim_core.config``), or, for ``commands`` and ``command-reference``, the ``mars-deploy``
parsers (``docs_commands``). ``--write`` re-renders every block in place;
``--check`` (and ``tests/test_docs.py``) fails naming each block that differs from its source,
and each ``--option`` the prose gives a command that does not have it.

    python tools/docs_results.py --write | --check
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# This checkout's packages ahead of any installed copy: the blocks describe the tree they are in.
for _path in (ROOT / "ros2_ws" / "src" / "marsdeploy_ros", ROOT / "tools", ROOT):
    if str(_path) in sys.path:
        sys.path.remove(str(_path))
    sys.path.insert(0, str(_path))

import docs_commands  # noqa: E402
from docs_commands import markdown_table as _table  # noqa: E402

from sim_core.interface.names import FAILURE_CAUSES, MARGIN_NAMES  # noqa: E402

DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BLOCK = re.compile(r"(<!-- results:([\w-]+) -->\n)(.*?)(<!-- /results:\2 -->)", re.S)


def load(path: str) -> dict:
    return json.loads((ROOT / path).read_text())


def _source(d: dict) -> str:
    p = d.get("provenance", {})
    return (
        f"\n<sub>From `{p.get('script')}` at commit {p.get('commit') or '?'} on "
        f"{p.get('date')} (Python {p.get('python')}, {p.get('cpus')} cores).</sub>\n"
    )


def _s(x: float | None, fmt: str = "{:.3f}") -> str:
    return "-" if x is None else fmt.format(x)


# ---- the model ------------------------------------------------------------------------------------
def verdict_line() -> str:
    d = load("docs/results/model.json")
    return f"```\n{d['verdict_line']}\n```\n"


def model_numbers() -> str:
    d = load("docs/results/model.json")
    tr = d["trim"]
    rows = [
        ["T_aero, Eq. (1) at 8 km and 65 m/s", f"{d['T_aero_Nm']:.3f} N m"],
        ["T_deploy at F = 0.7", f"{d['T_deploy_Nm']:.3f} N m"],
        [
            f"deployed-glide trim at {tr['height_m']:g} m (`mars-deploy trim`)",
            f"alpha {tr['alpha_deg']:.2f} deg, {tr['airspeed']:.1f} m/s, "
            f"flight-path angle {tr['gamma_deg']:.1f} deg",
        ],
    ]
    return _table(["quantity", "value"], rows) + _source(d)


def _margins(c: dict) -> str:
    m = c["margins"]
    return f"{m['load_factor']:+.2f} / {m['hinge_moment']:+.2f} / {m['wing_bending']:+.2f}"


def _locks(c: dict) -> str:
    lt = c["lock_time"]
    return " / ".join(_s(lt[w]) for w in ("right", "left"))


def cases() -> str:
    d = load("docs/results/model.json")
    rows = []
    for label, c in d["cases"].items():
        status = c["status"] + (f": {c['failure_reason']}" if c["failure_reason"] else "")
        rows.append([label, status, "" if c["failure_reason"] else _margins(c), _locks(c)])
    return _table(
        ["case", "status", "margins n / M_hinge / M_b", "locked right / left (s)"], rows
    ) + _source(d)


# ---- the paper check, the calibration, the sensitivity --------------------------------------------
FITTED = ("S01", "S08")  # docs/calibration_plan.md


def _mark(st: dict) -> str:
    return f"{st['measured']} ({'holds' if st['passed'] else 'fails'})"


def paper_check() -> str:
    d = load("docs/results/assumption_sensitivity.json")
    vs = d["variants"]
    cols = [
        ("previous model", {s["id"]: s for s in vs["previous_model"]["statements"]}),
        ("first study", {s["id"]: s for s in vs["first_study"]["statements"]}),
        ("second study", {s["id"]: s for s in vs["second_study"]["statements"]}),
        ("paper preset", {s["id"]: s for s in vs["paper_preset"]["statements"]}),
        ("hardware preset (defaults)", {s["id"]: s for s in vs["defaults"]["statements"]}),
    ]
    cal = cols[-1][1]
    rows = [
        [k, cal[k]["paper"], cal[k]["threshold"]]
        + [_mark(c[k]) for _, c in cols]
        + ["fitted" if k in FITTED else "validated"]
        for k in cal
    ]
    n_val = sum(s["passed"] for k, s in cal.items() if k not in FITTED)
    held = "; ".join(f"{name} {sum(s['passed'] for s in c.values())}" for name, c in cols)
    return (
        _table(["id", "the paper (Sec. 6)", "threshold", *(n for n, _ in cols), "role"], rows)
        + f"\nStatements held of {len(cal)}: {held} (the defaults: {n_val} of "
        f"{len(cal) - len(FITTED)} validated).\n" + _source(d)
    )


def sensitivity() -> str:
    d = load("docs/results/assumption_sensitivity.json")
    rows = []
    for v in d["variants"].values():
        rows.append(
            [
                v["label"] + (" (re-scored)" if v.get("rescored") else ""),
                v["design_status"],
                v["n_min_total_design"],
                str(v["count"]),
                ", ".join(v["passed"]) or "-",
            ]
        )
    return _table(
        [
            "option (one change from the defaults)",
            "design point, per dispersion",
            "n_min_total at (0.7, 1.0)",
            "statements held",
            "which",
        ],
        rows,
    ) + _source(d)


# the rows of the sensitivity study that are whole models, not one change from the defaults
WHOLE_MODELS = ("defaults", "previous_model", "first_study", "second_study", "paper_preset")


def blockers() -> str:
    """For each statement the defaults fail: the one-change options under which it holds."""
    d = load("docs/results/assumption_sensitivity.json")
    vs = d["variants"]
    cal = {x["id"]: x for x in vs["defaults"]["statements"]}
    rows = []
    for k, st in cal.items():
        if st["passed"]:
            continue
        fixes = [v["label"] for n, v in vs.items() if n not in WHOLE_MODELS and k in v["passed"]]
        rows.append([k, st["paper"], st["measured"], "; ".join(fixes) or "none of the options"])
    return _table(["id", "the paper", "the defaults", "holds instead with"], rows) + _source(d)


def calibration_search() -> str:
    d = load("docs/results/calibration.json")
    cands = d["candidates"]
    w = d["winner"]
    ranked = sorted(cands, key=lambda r: (*r["score"], -r["index"]), reverse=True)[:5]
    keys = [p["key"] for p in d["parameters"]]
    rows = [
        [
            str(r["index"]),
            *(f"{r['parameters'][k]:.3g}" for k in keys),
            _s(r["n_min_total_design"], "{:.2f}"),
            _s(r["F_min"], "{:.3g}"),
            f"{int(r['S01']) + int(r['S08'])}",
        ]
        for r in ranked
    ]
    short = [k.split(".")[-1] for k in keys]
    return (
        f"{len(cands)} candidates in {d['wall_s'] / 60:.1f} min; the winner is candidate "
        f"{w['index']}. The five best:\n\n"
        + _table(["candidate", *short, "n_min_total (S01)", "F_min (S08)", "fitted held"], rows)
        + _source(d)
    )


def _ranked(scored: list[dict]) -> tuple[list[dict], dict[int, int]]:
    """A calibration study's scored candidates best first (its score, a tuple compared
    lexicographically, then the lower index), and each one's rank by index."""
    ranked = sorted(scored, key=lambda r: (tuple(-x for x in r["score"]), r["index"]))
    return ranked, {r["index"]: i for i, r in enumerate(ranked)}


def _score_table(ranked: list[dict], keys: list[str], fmt: str) -> tuple[list[str], list[list]]:
    """The head and the rows (in rank order) of a study's score table: rank, candidate, each
    parameter (``fmt``), the design point's n_min_total, F_min and how many fitted statements
    hold."""
    head = ["rank", "candidate", *(k.split(".")[-1] for k in keys)]
    head += ["n_min_total (S01)", "F_min (S08)", "fitted held"]
    rows = [
        [
            str(i),
            str(r["index"]),
            *(fmt.format(r["parameters"][k]) for k in keys),
            _s(r["n_min_total_design"], "{:.2f}"),
            _s(r["F_min"], "{:.3g}"),
            f"{int(r['S01']) + int(r['S08'])}",
        ]
        for i, r in enumerate(ranked)
    ]
    return head, rows


def _tried(guard: dict, rank_of: dict[int, int]) -> list[tuple[str, dict]]:
    """The guard's tries (candidate index as text: its record) in rank order."""
    return sorted(guard.items(), key=lambda kv: rank_of[int(kv[0])])


def calibration_2() -> str:
    d = load("docs/results/calibration_2.json")
    cands = d["candidates"]
    adm = [c for c in cands if c.get("admissible")]
    out = [c for c in cands if not c.get("admissible")]
    creep = sum(1 for c in out if not c["creep_ok"])
    vac = sum(1 for c in out if not c["vacuum_ok"])
    latch = sum(1 for c in out if not c["latch_ok"])
    scored = [c for c in adm if "score" in c]
    ranked, rank_of = _ranked(scored)
    head, rows = _score_table(ranked, [p["key"] for p in d["parameters"]], "{:.3g}")
    best = _table(head, rows[:5])
    if len(rows) > 5:
        best += (
            f"\n<details><summary>The other {len(rows) - 5} scored candidates, in rank order"
            "</summary>\n\n" + _table(head, rows[5:]) + "\n</details>\n"
        )
    tried = _tried(d["guard"], rank_of)
    guard = _table(
        [
            "rank",
            "candidate",
            "MC P(success) [95 %], 400 joint",
            "neighbours",
            "end T_SR + 4 s: statuses changed",
            "parts held",
        ],
        [
            [
                str(rank_of[int(k)]),
                k,
                f"{g['mc']['p_success']:.3f} [{g['mc']['ci_low']:.3f}, {g['mc']['ci_high']:.3f}]",
                "no failure, locks >= 0.5 s early" if g["neighbours_ok"] else "fails",
                f"{g['late_end_changed']} of {g['late_end_runs']} ({g['late_end_share']:.1%})",
                f"{g['parts_passed']} of 3",
            ]
            for k, g in tried
        ],
    )
    w = d.get("winner")
    verdict = (
        "The guard's tries are not finished (at most 24, or 90 minutes): no default is chosen yet."
        if w is None
        else f"Chosen: candidate {w['index']} ({w['rule']})."
    )
    return (
        f"{len(cands)} candidates: {len(adm)} admissible; {len(out)} not ({creep} creep longer "
        f"than 0.5 s, {vac} lock later than 1 s after release in vacuum, {latch} latch too "
        f"soft). Scored within the budget: {len(scored)} of {len(adm)} "
        f"({d['scoring_spent_s'] / 60:.1f} of 45 min). S01 holds for "
        f"{sum(r['S01'] for r in scored)}, S08 for {sum(r['S08'] for r in scored)}. "
        f"The five best:\n\n"
        + best
        + f"\nThe cliff guard{' so far' if w is None else ''} ({len(tried)} tried, "
        f"{d['guard_spent_s'] / 60:.1f} of 90 min):\n\n" + guard + f"\n{verdict}\n" + _source(d)
    )


FAMILY_TITLES = {
    "paper": "`paper`: a compliant stop",
    "hardware": "`hardware`: a rate damper and a latch",
}


def calibration_3() -> str:
    """The third study (docs/calibration_plan_3.md): per family the admissibility, the scores of
    the best, the guards tried and the choice; the default preset by section 6; what the
    choices cost and how near their neighbours stay (section 7)."""
    d = load("docs/results/calibration_3.json")
    out = []
    for name, fam in d["families"].items():
        plan = d["families_plan"][name]
        cands = fam["candidates"]
        adm = [c for c in cands if c.get("admissible")]
        scored = [c for c in adm if "score" in c]
        ranked, rank_of = _ranked(scored)
        keys = [p["key"] for p in plan["parameters"]]
        head, rows = _score_table(ranked[:5], keys, "{:.4g}")
        tried = _tried(fam["guard"], rank_of)
        guard = _table(
            ["rank", "candidate", "neighbours: no failure, locks >= 0.5 s early", "end T_SR + 4 s"],
            [
                [
                    str(rank_of[int(k)]),
                    k,
                    "holds" if g["neighbours_ok"] else "fails",
                    f"{g['late_end_changed']} of {g['late_end_runs']} statuses changed "
                    f"({g['late_end_share']:.1%})",
                ]
                for k, g in tried
            ],
        )
        w = fam.get("winner")
        choice = (
            "no choice yet"
            if w is None
            else (
                f"Chosen: candidate {w['index']} ({w['rule']}): "
                + ", ".join(f"`{k}` {w['parameters'][k]:.4g}" for k in keys)
                + f"; the design point's n_min_total {w['n_min_total_design']:.2f}, F_min "
                f"{_s(w['F_min'], '{:.3g}')}, status "
                + ", ".join(f"{k} {v}" for k, v in w["design_status"].items())
                + "."
            )
        )
        out.append(
            f"**{FAMILY_TITLES[name]}.** {len(cands)} candidates, {len(adm)} admissible (both "
            f"wings lock in vacuum at F 0.5), {len(scored)} scored in "
            f"{fam['scoring_spent_s'] / 60:.1f} of {plan['budget_min']:g} min; S01 holds for "
            f"{sum(r['S01'] for r in scored)}, S08 for {sum(r['S08'] for r in scored)}. The five "
            "best:\n\n" + _table(head, rows) + f"\nThe direct guards ({len(tried)} tried, "
            f"{fam['guard_spent_s'] / 60:.1f} of 45 min):\n\n" + guard + f"\n{choice}\n"
        )
        m = fam.get("measured")
        if m:
            sc = m["stroke_cost"]
            nb = m["neighbours"]
            out.append(
                f"What it costs at the design point: overtravel after the arrival "
                f"{sc['left']['overtravel_deg']:.2f} deg (left), {sc['right']['overtravel_deg']:.2f} "
                f"deg (right); static give in flight {sc['left']['static_give_deg']:.2f} / "
                f"{sc['right']['static_give_deg']:.2f} deg; the 18 N m limit moment would deflect "
                f"its {'stop' if name == 'paper' else 'latch'} by {sc['deflection_at_18Nm_deg']:.2f} "
                f"deg; lock slack {sc['lock_slack_s']:.2f} s. Its grid holds "
                f"{len(m['choice']['passed'])} of 16 statements ({', '.join(m['choice']['passed'])}); "
                "each calibrated value at 0.9 and 1.1 times itself: "
                + "; ".join(
                    f"{k.rsplit('*', 1)[0].split('.')[-1]} x{k.rsplit('*', 1)[1]}: "
                    + (f"{', '.join(v['changed'])} change" if v["changed"] else "none changes")
                    for k, v in nb.items()
                )
                + ".\n"
            )
    dflt = d.get("default")
    if dflt:
        q = dflt["qualifies"]
        out.append(
            f"The default (plan section 6): **{dflt['preset']}** ({dflt['rule']}; "
            + "; ".join(
                f"{n}: design point {'succeeds' if v['S16'] else 'does not succeed'}, guards "
                f"{'passed' if v['guards'] else 'failed'}"
                for n, v in q.items()
            )
            + ").\n"
        )
    return "\n".join(out) + _source(d)


def mechanism_audit() -> str:
    d = load("docs/results/mechanism_audit.json")
    rows = []
    for name, v in d["variants"].items():
        nom = v["nominal"]

        def dm(k: str, key: str, v=v, nom=nom) -> str:
            a, b = v[f"{k}-1sigma"], v[f"{k}+1sigma"]
            if key == "rate":
                x = [r["left_entry_rate"] for r in (a, nom, b)]
                return " / ".join("-" if z is None else f"{z:.1f}" for z in x)
            if key == "hinge":
                return " / ".join(f"{r['hinge_moment']['max']:.1f}" for r in (a, nom, b))
            if key == "alpha":
                return " / ".join(f"{r['alpha_A']['max']:.0f}" for r in (a, nom, b))
            return " / ".join(r["status"][0] for r in (a, nom, b))

        rows.append(
            [
                name,
                dm("gust", "rate"),
                dm("gust", "hinge"),
                dm("pitch", "alpha"),
                dm("pitch", "status"),
                dm("drop_speed", "hinge"),
            ]
        )
    return _table(
        [
            "option",
            "gust -/0/+1 sigma: left wing entering the absorber (rad/s)",
            "gust: peak hinge moment (N m)",
            "pitch: largest angle of attack (deg)",
            "pitch: status (s/d/f)",
            "drop speed: peak hinge moment (N m)",
        ],
        rows,
    ) + _source(d)


def _failures(s: dict) -> str:
    """'12 tips in contact (pitch 8.7 to 15.6 deg)', the failed samples by cause and where from."""
    from sim_core.robustness.analysis import band_text

    out = []
    for c, k in s["failure_causes"].items():
        if k:
            where = band_text(s.get("failure_bands", {}), c)
            out.append(f"{k} {c}" + (f" ({where})" if where else ""))
    return "; ".join(out) or "none"


def montecarlo() -> str:
    d = load("docs/results/montecarlo.json")
    rows = []
    for preset, res in d.items():
        if preset == "provenance":
            continue
        per_d = res["one_at_a_time"]["per_dispersion"]
        for name, per in [*per_d.items(), ("joint", res["joint"])]:
            rows.append(
                [
                    preset,
                    name,
                    str(per["samples"]),
                    f"{per['p_success']:.3f} [{per['ci_low']:.3f}, {per['ci_high']:.3f}]",
                    f"{per['n_sigma']:.2f}" + (" (combined)" if name == "joint" else ""),
                    f"{per['p_sigma']:.3f}",
                    _failures(per),
                ]
            )
    return _table(
        [
            "preset",
            "dispersion",
            "samples",
            "P(success) [95 % CI]",
            "sigma level",
            "Phi(n)",
            "failed: cause (where from)",
        ],
        rows,
    ) + _source(d)


def presets() -> str:
    """The shipped presets (docs/configuration.md): each with its summary, the keys it sets, and
    what it gives on the paper's grid and at its design point (the sensitivity study's grid, the
    design-point Monte Carlo, the third study's stroke cost)."""
    from sim_core.config import preset_summary, read_yaml_file
    from sim_core.config import presets as shipped
    from sim_core.scenario import flatten_keys

    sens = load("docs/results/assumption_sensitivity.json")["variants"]
    mc = load("docs/results/montecarlo.json")
    cal = load("docs/results/calibration_3.json")
    grid_of = {"hardware": "defaults", "paper": "paper_preset"}
    dflt = cal["default"]["preset"]
    rows = []
    for name, path in shipped().items():
        keys = flatten_keys(read_yaml_file(path, "--preset"))
        v = sens[grid_of[name]]
        j = mc[name]["joint"]
        sc = cal["families"][name]["measured"]["stroke_cost"]
        rows.append(
            [
                f"`{name}`" + (" (the defaults)" if name == dflt else ""),
                preset_summary(name),
                ", ".join(f"`{k}` {val}" for k, val in keys.items() if k.startswith("hinges.")),
                f"{v['count']} of 16 ({', '.join(v['passed'])})",
                f"{v['n_min_total_design']}",
                f"{j['p_success']:.3f} [{j['ci_low']:.3f}, {j['ci_high']:.3f}]",
                f"{sc['lock_slack_s']:.2f} s; {sc['left']['overtravel_deg']:.1f} deg; "
                f"{sc['left']['static_give_deg']:.1f} deg",
            ]
        )
    return _table(
        [
            "preset",
            "what it is",
            "the hinge keys it sets (and the a-priori choices of docs/calibration_plan_3.md)",
            "paper check",
            "n_min_total at (0.7, 1.0)",
            "joint Monte Carlo at (0.7, 1.0), 1000 samples",
            "lock slack; left overtravel; static give",
        ],
        rows,
    ) + _source(load("docs/results/montecarlo.json"))


# ---- the configuration reference ------------------------------------------------------------------
def config() -> str:
    """Every config key with its default, unit, bounds and reason (docs/configuration.md)."""
    from sim_core.config import reference_markdown

    return reference_markdown()


# ---- benchmarks -----------------------------------------------------------------------------------
def bench_simulate() -> str:
    d = load("benchmarks/results.json")
    rows = [
        [
            "nominal run (F 0.7, T_SR 1.0 s, 3 s simulated), median wall",
            f"{d['median_wall_ms']:.1f} ms ({d['steps']} steps); target 50 ms",
        ],
        ["runs per second (one core)", f"{d['runs_per_s_one_core']:.0f}"],
        [
            "2205-run grid on one core (estimate)",
            f"{d['grid_2205_runs_estimate_s_one_core']:.0f} s",
        ],
        ["one-off compile (empty cache)", f"{d['first_call_compile_s']:.0f} s, cached afterwards"],
        [
            "first call in a new process with a warm cache",
            f"{d['first_call_cached_s']:.2f} s (plus {d['import_s']:.2f} s import)",
        ],
        [
            "margin error of ABM (default tolerance) vs DOP853 at rtol 1e-11",
            f"{d['abm_margin_error']:.1e}",
        ],
        [
            f"DOP853 at equal accuracy (rtol {d['dop853_rtol_equal_accuracy']:.0e}), median wall",
            f"{d['dop853_median_wall_ms']:.0f} ms",
        ],
        ["speed ratio DOP853 / ABM at equal accuracy", f"{d['speed_ratio_dop853_over_abm']:.0f}x"],
    ]
    return _table(["quantity", "value"], rows) + _source(d)


def step_study() -> str:
    """The step-convergence study (tools/step_study.py): each candidate against the tight
    reference on each preset, the latched wing held rigid against it resolved, the rule's pick."""
    d = load("docs/results/step_study.json")
    b = d["bounds"]
    ref = d["reference"]
    out = [
        f"Reference: rtol = atol = {ref['integrator.rtol']}, h_max {ref['integrator.h_max_s']} "
        f"s, latch resolved. Bounds: margins within {b['margin']['load_factor']} g (load "
        f"factor), {b['margin']['hinge_moment']} N m (hinge), {b['margin']['wing_bending']} N m "
        f"(bending), lock times within {1e3 * b['lock_s']:g} ms, the same status; a design "
        f"point's status the same and n_min_total within {b['n_min_total']} (capped at "
        f"{b['n_min_total_cap']:g}); at most {100 * b['runs_out_max']:g} % of the runs and "
        f"{100 * b['points_out_max']:g} % of the points outside.\n",
    ]
    deltas = [
        "runs outside",
        "points outside",
        "max delta load factor, g",
        "max delta hinge, N m",
        "max delta bending, N m",
        "max delta lock, ms",
        "max delta n_min_total",
    ]

    def compared(c: dict, digits: int) -> list[str]:
        """A comparison's cells under ``deltas`` (convergence.Comparison.to_dict)."""
        m = c["max_margin_delta"]
        return [
            f"{c['runs_out']} of {c['runs']}",
            f"{c['points_out']} of {c['points']}",
            *(f"{m[k]:.{digits}g}" for k in ("load_factor", "hinge_moment", "wing_bending")),
            f"{1e3 * c['max_lock_delta_s']:.2g}",
            f"{c['max_sigma_delta']:.{digits}g}",
        ]

    head = ["candidate", "CPU ms/run", *deltas, "paper check changed", "within"]
    for preset, p in d["presets"].items():
        rows = [["reference", f"{p['reference_cpu_ms_per_run']:.2f}", *["-"] * 9]]
        for name, c in p["candidates"].items():
            rows.append(
                [
                    name,
                    f"{c['cpu_ms_per_run']:.2f}",
                    *compared(c, 3),
                    ", ".join(c["paper_check_changed"]) or "none",
                    "yes" if c["within"] else "**no**",
                ]
            )
        out.append(f"\n**{preset}** (against the reference)\n\n" + _table(head, rows))
        rigid = [
            [name, c["against"], *compared(c, 2)] for name, c in p["rigid_against_resolved"].items()
        ]
        out.append(
            f"\n**{preset}**: the latched wing held rigid against it resolved\n\n"
            + _table(["rigid", "against", *deltas], rigid)
        )
    chosen = d["chosen"]
    out.append(
        "\nThe rule's pick: "
        + (
            f"**{chosen}**."
            if chosen
            else "**none**: no candidate is within bounds on both presets."
        )
        + "\n"
    )
    return "".join(out) + _source(d)


def bench_aims() -> str:
    """The performance round's aims against the benchmarks' results, and the average cost of an
    evaluation the nominal run's aim would need at its steps."""
    k = load("benchmarks/results_kernel.json")
    g = load("benchmarks/results_grid.json")
    m = load("benchmarks/results_mc_check.json")
    aim_ms = 3.0
    left_ms = aim_ms - k["rest_ms"] - k["event_location_ms"] - k["step_control_ms"]
    need_us = 1e3 * left_ms / k["evaluations"]
    now_us = 1e3 * k["floor_ms"] / k["evaluations"]

    def met(value: float, aim: float) -> str:
        return "yes" if value <= aim else "**no**"

    rows = [
        ["nominal run (`bench_kernel.py`)", f"{aim_ms:g} ms", f"{k['wall_ms']:.2f} ms",
         met(k["wall_ms"], aim_ms)],
        [f"full paper grid's runs, {g['workers']} processes (`grid --no-report`)", "6 s",
         f"{g['grid_wall_s']:.1f} s (with the report {g['grid_wall_s_with_report']:.1f} s)",
         met(g["grid_wall_s"], 6.0)],
        [f"`grid mc-check` {m['points']} x 4 x {m['samples']}", f"{m['target_s']:.0f} s",
         f"{m['wall_s_one_at_a_time']:.0f} s", met(m["wall_s_one_at_a_time"], m["target_s"])],
        ["average evaluation, for the nominal run's aim at its steps", f"{need_us:.2f} us",
         f"{now_us:.2f} us", met(now_us, need_us)],
    ]  # fmt: skip
    return _table(["quantity", "aim", "measured", "met"], rows) + "".join(map(_source, (k, g, m)))


def bench_kernel() -> str:
    d = load("benchmarks/results_kernel.json")
    rows = [
        ["whole run (`simulate`), median wall", f"{d['wall_ms']:.2f} ms"],
        [
            "compiled ABM loop (`integrator.run`)",
            f"{d['kernel_ms']:.2f} ms: {d['steps']} steps, {d['evaluations']} evaluations "
            f"({d['evaluations_per_step']:.2f} a step)",
        ],
        [
            "event location (Brent on the interpolant)",
            f"{d['event_location_ms']:.2f} ms ({d['events_located']} events)",
        ],
        [
            "the rest (event loop, flight software loop, evaluation, model)",
            f"{d['rest_ms']:.2f} ms",
        ],
        ["one evaluation with the loads (`rhs`)", f"{d['rhs_us']:.2f} us"],
        ["one evaluation without (`derivative`)", f"{d['derivative_us']:.2f} us"],
        ["the load recovery (their difference)", f"{d['load_recovery_us']:.2f} us"],
        ["floor: the run's evaluations at those costs", f"{d['floor_ms']:.2f} ms"],
        ["step control (compiled loop minus floor)", f"{d['step_control_ms']:.2f} ms"],
        ["compiled loop / floor", f"{d['kernel_over_floor']:.2f}"],
        ["whole run / floor", f"{d['wall_over_floor']:.2f}"],
    ]
    return _table(["part of the nominal run", "time"], rows) + _source(d)


def bench_refinement() -> str:
    d = load("benchmarks/results.json")
    rows = [
        [tol + (" (default)" if tol == "1e-06" else "")] + [f"{e[k]:+.1e}" for k in MARGIN_NAMES]
        for tol, e in d["margin_error_vs_tolerance"].items()
    ]
    return _table(
        ["ABM rtol = atol", "load_factor", "hinge_moment (N m)", "wing_bending (N m)"], rows
    ) + _source(d)


def bench_graph() -> str:
    d = load("benchmarks/results_graph.json")
    t = d["sim_time_s"]
    r = d["rtf1"]
    rows = [
        [
            f"one scenario, `mars-deploy graph --rtf 0`, process start to exit ({t:g} s simulated)",
            f"{d['scenario_s']:.1f} s",
        ],
        [
            "the same with `--record` (until the MCAP is closed)",
            f"{d['scenario_recorded_s']:.1f} s",
        ],
        [
            "node work: the simulator's stepping loop, t = 0 to the end",
            f"{d['node_work_s']:.2f} s: {d['node_work_rtf']:.1f}x real time",
        ],
        [
            "node work, recorded (in the simulator's process)",
            f"{d['node_work_recorded_s']:.2f} s: {d['node_work_recorded_rtf']:.1f}x real time",
        ],
        [
            "real-time factor 1, /clock rate (median period; mean)",
            f"{r['rate_hz']:.1f} Hz; {r['mean_rate_hz']:.1f} Hz",
        ],
        [
            "real-time factor 1, period jitter p50 / p99 (at a recorder node)",
            f"{r['jitter_p50_ms']:.2f} / {r['jitter_p99_ms']:.1f} ms",
        ],
        [
            "MCAP write (serialized Odometry, the recordings' writer)",
            f"{d['mcap_write_msgs_per_s']:,.0f} msg/s, {d['mcap_write_MB_per_s']:.0f} MB/s",
        ],
    ]
    return _table(["quantity", f"median of {d['repeat']}"], rows) + _source(d)


def bench_fsil() -> str:
    d = load("benchmarks/results_fsil.json")
    n, s, per = d["scenarios"], d["suite_s"], d["per_scenario_s"]
    g = d["graph_rtf"]
    rows = [
        [
            f"{n}-scenario suite, `mars-deploy fsil SUITE --rtf 0`, process start to exit",
            f"{s['one']:.1f} s ({per['one']:.2f} s a scenario)",
        ],
        ["the same with `--jobs 2` (two graphs)", f"{s['jobs2']:.1f} s ({per['jobs2']:.2f} s)"],
        [
            "the same with `--record DIR` (one MCAP per scenario, written in the simulator's "
            "process); over the unrecorded suite",
            f"{s['record']:.1f} s ({per['record']:.2f} s); {s['record'] / s['one']:.2f}x",
        ],
        [
            "the same, SingleThreadedExecutor in every node instead of EventsExecutor",
            f"{s['single_executor']:.1f} s ({per['single_executor']:.2f} s)",
        ],
        [
            "stepping loop in the suite (simulated / wall time, per scenario)",
            f"{d['suite_stepping_rtf']:.1f}x real time (SingleThreadedExecutor: "
            f"{d['suite_stepping_rtf_single_executor']:.1f}x)",
        ],
        [
            "one `mars-deploy graph --rtf 0`: stepping loop; with `--record`",
            f"{g['plain']:.1f}x real time; {g['recorded']:.1f}x real time",
        ],
    ]
    if "suite_s_baseline" in d:
        b = d["suite_s_baseline"]
        rows.append(
            [
                f"before (commit {b['commit']}, the recorder node receiving every sample), the "
                "same run: the suite; with `--record`; over the unrecorded suite",
                f"{b['one']:.1f} s; {b['record']:.1f} s; {b['record_over_one']:.2f}x",
            ]
        )
    if "message_cost_s" in d:
        m = d["message_cost_s"]
        rows.append(
            [
                "one serialized odometry from one process to another (the contract's stream QoS, "
                "loopback profile): CPU to publish; to receive",
                f"{m['publish_s'] * 1e6:.0f} us; {m['receive_s'] * 1e6:.0f} us",
            ]
        )
    return _table(["quantity", f"median of {d['repeat']}"], rows) + _source(d)


def bench_fsil_cpu() -> str:
    """Each node's CPU per simulated second of a recorded graph; with a baseline measured in
    the same run (``--baseline``), before and after side by side."""
    d = load("benchmarks/results_fsil.json")
    c, b = d["recorded_graph_cpu"], d.get("recorded_graph_cpu_baseline")

    def cell(v: float) -> str:
        return f"{v:.3f} s ({1.0 / v:.1f}x)" if v > 0 else "-"

    nodes = list(c["cpu_s_per_sim_s"])
    rows = []
    for n in nodes:
        row = [f"`{n}`", cell(c["cpu_s_per_sim_s"][n])]
        rows.append(row if b is None else [row[0], cell(b["cpu_s_per_sim_s"][n]), row[1]])
    total = [
        f"all nodes, on {c['cores']} cores",
        f"{c['total_cpu_s_per_sim_s']:.3f} s ({c['rtf_bound']:.1f}x)",
    ]
    if b is not None:
        total.insert(1, f"{b['total_cpu_s_per_sim_s']:.3f} s ({b['rtf_bound']:.1f}x)")
    rows.append(total)
    head = ["node of a recorded graph", "CPU per simulated second (real-time bound)"]
    if b is not None:
        head = [head[0], f"before (commit {b['commit']})", "now"]
    return _table(head, rows) + _source(d)


def bench_fsil_cluster() -> str:
    """A 200-case matrix three ways: two local graphs, a local Dask cluster, offline."""
    d = load("benchmarks/results_fsil_cluster.json")
    n, s, per = d["scenarios"], d["suite_s"], d["per_scenario_s"]
    rows = [
        [f"{n}-case matrix, `fsil SUITE --jobs 2` (two graphs, local)",
         f"{s['jobs2']:.1f} s ({per['jobs2']:.2f} s a case)"],
        ["the same with `--scheduler ADDRESS` (a local cluster: 2 workers, 1 thread each)",
         f"{s['cluster']:.1f} s ({per['cluster']:.2f} s); {d['cluster_over_jobs2']:.2f}x the "
         "local graphs"],
        ["the same with `--offline --jobs 2` (no graph)",
         f"{s['offline']:.1f} s ({per['offline']:.3f} s)"],
    ]  # fmt: skip
    return _table(["way", f"median of {d['repeat']}, process start to exit"], rows) + _source(d)


def bench_view() -> str:
    d = load("benchmarks/results_view.json")
    rows = [
        [
            "log a 3 s deployment (601 samples) to .rrd, median of 5",
            f"{d['deployment_log_s'] * 1e3:.0f} ms ({d['deployment_rrd_bytes'] / 1e6:.1f} MB)",
        ],
        [
            "view a whole 441-point grid store (maps + 441 nominal runs re-simulated), one process",
            f"{d['grid_441_s']:.1f} s ({d['grid_rrd_bytes'] / 1e6:.1f} MB)",
        ],
    ]
    return _table(["quantity", "value"], rows) + _source(d)


def bench_grid() -> str:
    d = load("benchmarks/results_grid.json")
    rows = [
        [
            f"full paper grid, 2205 runs (+5 at the paper's point), {d['workers']} processes",
            f"{d['grid_wall_s']:.1f} s wall (aim 6 s), {d['grid_runs_per_s']:.0f} runs/s",
        ],
        ["the same plus the report and its figures", f"{d['grid_wall_s_with_report']:.1f} s"],
        [
            f"Monte Carlo, {d['montecarlo_samples'] - 5} joint samples (+5 sensitivity runs)",
            f"{d['montecarlo_wall_s']:.1f} s, {d['montecarlo_runs_per_s']:.0f} runs/s",
        ],
    ]
    return _table(["quantity", f"median of {d['repeat']}"], rows) + _source(d)


def bench_compare(path: str = "benchmarks/results_compare.json") -> str:
    d = load(path)
    rows = [
        [
            f"nominal run, median of 40 calls ({d['steps']['new']} vs {d['steps']['old']} steps)",
            f"{d['nominal_new_s'] * 1e3:.1f} ms",
            f"{d['nominal_old_s'] * 1e3:.1f} ms",
            f"{d['nominal_ratio']:.2f}",
        ],
    ]
    if "design_new_s" in d:  # measured since the design change was timed too
        rows.append(
            [
                "the same with a design change, `simulate(cfg, F=0.7, T_SR=1.0)`",
                f"{d['design_new_s'] * 1e3:.1f} ms",
                f"{d['design_old_s'] * 1e3:.1f} ms",
                f"{d['design_ratio']:.2f}",
            ]
        )
    rows.append(
        [
            "full paper grid, 2 processes, whole command",
            f"{d['grid_new_s']:.1f} s",
            f"{d['grid_old_s']:.1f} s",
            f"{d['grid_ratio']:.2f}",
        ]
    )
    table = _table(
        ["quantity", "this tree", f"revision {d['base']}", "ratio (median of pairs)"], rows
    )
    if "grid_runs_differing" in d:  # the two trees' grid stores compared run by run
        table += (
            f"\nStored results (status, failure reason, margins, lock times, extrema) that differ "
            f"between the two trees' grids: {d['grid_runs_differing']} of {d['grid_runs']} runs"
        )
        if "grid_runs_outside_bounds" in d:  # counted since the step study's bounds exist
            table += (
                f"; outside the step study's bounds of a run (docs/model.md): "
                f"{d['grid_runs_outside_bounds']}"
            )
        table += ".\n"
    return table + _source(d)


def fsil_montecarlo() -> str:
    """The closed loop against the fixed delays on each preset (tools/fsil_montecarlo.py)."""
    d = load("docs/results/fsil_montecarlo.json")
    names = {"dispersions": "dispersions", "dispersions_actuator_faults": "+ actuator, faults"}
    paper = f"fixed_T_SR={d['paper_T_SR']:g}"
    rows, notes = [], []
    for preset, res in d["presets"].items():
        best = f"fixed_T_SR={res['best_fixed_T_SR']:g}"
        for c, label in names.items():
            camp = res["campaigns"][c]
            policies = [
                ("closed_loop", "closed loop (sensed fallback)"),
                ("closed_loop_timeout", "closed loop, timeout fallback"),
                (paper, f"fixed T_SR = {d['paper_T_SR']:g} s (the paper's)"),
            ]
            if best != paper:
                policies.append((best, f"fixed T_SR = {res['best_fixed_T_SR']:g} s (best)"))
            for key, pol in policies:
                s = camp["policies"][key]
                m5 = s["margin_p05"]
                rows.append(
                    [
                        preset,
                        label,
                        pol,
                        f"{s['p_success']:.3f} [{s['ci_low']:.3f}, {s['ci_high']:.3f}]",
                        " / ".join(f"{m5[k]:.2f}" for k in MARGIN_NAMES),
                        f"{s['t_right_median']:.3f}" if s["t_right_median"] is not None else "-",
                    ]
                )
            for key, pol in (
                ("closed_loop_minus_paper_fixed", "closed loop - the paper's fixed delay"),
                ("closed_loop_minus_timeout_fallback", "closed loop - its timeout fallback"),
            ):
                diff = camp[key]
                rows.append(
                    [
                        preset,
                        label,
                        f"{pol} (paired)",
                        f"{diff['difference']:+.3f} [{diff['ci_low']:+.3f}, {diff['ci_high']:+.3f}]",
                        f"{diff['only_first']} samples succeed only with the closed loop, "
                        f"{diff['only_second']} only with the other",
                        "",
                    ]
                )
        fixed = res["campaigns"]["dispersions"]["policies"]
        sweep = ", ".join(
            f"{t:g} s: {fixed[f'fixed_T_SR={t:g}']['p_success']:.3f}" for t in d["fixed_T_SR"]
        )
        per = res["campaigns"]["dispersions_actuator_faults"]["per_fault"]
        faults = "; ".join(
            f"{name}: {v['closed_loop']['p_success']:.3f} vs {v['best_fixed']['p_success']:.3f} "
            f"({v['closed_loop']['samples']} samples)"
            for name, v in per.items()
        )
        lost = "; ".join(
            f"{pol} {', '.join(f'{k} {why}' for why, k in s['not_success'].items()) or 'none'}"
            for key, pol in (("closed_loop", "closed loop"), (paper, "the paper's fixed delay"))
            for s in [fixed[key]]
        )
        notes.append(
            f"**{preset}**: fixed T_SR sweep (dispersions only, P(success)): {sweep}. What the "
            f"samples that did not succeed ended in (dispersions only): {lost}. Per fault "
            f"(closed loop vs the best fixed, T_SR {res['best_fixed_T_SR']:g} s): {faults}. "
            f"{res['runs']} runs in {res['wall_s']:.0f} s on {d['workers']} workers."
        )
    table = _table(
        [
            "preset",
            "campaign",
            "policy",
            "P(success) [95 %]",
            "5th pct. margins: n / hinge / bending",
            "median right release, s",
        ],
        rows,
    )
    return (
        table
        + "\n"
        + "\n\n".join(notes)
        + f"\n\n{d['samples']} joint samples per policy and campaign, seed {d['seed']}, "
        f"F = {d['F']:g}.\n" + _source(d)
    )


def bench_mc_check() -> str:
    d = load("benchmarks/results_mc_check.json")
    rows = [
        [
            f"441 points x 4 dispersions x {d['samples']} samples, {d['workers']} processes, "
            "whole command",
            f"{d['wall_s_one_at_a_time']:.0f} s (aim {d['target_s']:.0f} s), "
            f"{d['runs_per_s_one_at_a_time']:.0f} runs/s",
        ],
        [
            f"then {d['samples']} joint samples at every point ({d['runs_joint']} runs)",
            f"{d['wall_s_joint']:.0f} s, {d['runs_per_s_joint']:.0f} runs/s",
        ],
    ]
    return _table(["quantity", f"median of {d['repeat']}"], rows) + _source(d)


def mc_check_defaults() -> str:
    d = load("benchmarks/results_mc_check.json")
    s = d["summary"]
    causes = FAILURE_CAUSES
    head = "failed samples there: " + ", ".join(c.replace(" at the end", "") for c in causes)
    found = _table(
        ["dispersion", "over-confident points", "largest gap: point, n, implied, MC [upper]", head],
        [
            [
                m,
                f"{k} of {s['points']}",
                f"F {w['F']:g}, T_SR {w['T_SR']:g} s: n {w['n']:.2f}, {w['p_implied']:.4f}, "
                f"{w['p_mc']:.3f} [{w['ci_high']:.3f}]",
                ", ".join(str(s["causes_over_confident"][m][c]) for c in causes),
            ]
            for m, k in s["over_confident"].items()
            for w in [s["worst"][m]]
        ],
    )
    design = d.get("design_point")
    at = ""
    if design:
        at = "\n\nAt the paper's design point (F 0.7, T_SR 1.0 s), the same samples:\n\n" + _table(
            ["dispersion", "P(success) [95 % CI]", "implied by n", "failed: cause (where from)"],
            [
                [
                    m,
                    f"{r['p_mc']:.3f} [{r['ci_low']:.3f}, {r['ci_high']:.3f}]",
                    f"{r['p_implied']:.3f} (n {r['n']:.2f})"
                    + (" over-confident" if r["over_confident"] else ""),
                    "; ".join(f"{k} {c} ({r['bands'][c]})" for c, k in r["failures"].items())
                    or "none",
                ]
                for m, r in design.items()
                if isinstance(r, dict)
            ],
        )
    return (
        f"{d['samples']} samples of each dispersion and {d['samples']} joint samples at each of "
        f"the {d['points']} points, seed 1:\n\n" + found + at + _source(d)
    )


RENDERERS: dict[str, Callable[[], str]] = {
    "verdict-line": verdict_line,
    "model-numbers": model_numbers,
    "cases": cases,
    "paper-check": paper_check,
    "sensitivity": sensitivity,
    "calibration-search": calibration_search,
    "calibration-2": calibration_2,
    "calibration-3": calibration_3,
    "blockers": blockers,
    "mechanism-audit": mechanism_audit,
    "montecarlo": montecarlo,
    "bench-simulate": bench_simulate,
    "bench-refinement": bench_refinement,
    "bench-kernel": bench_kernel,
    "bench-aims": bench_aims,
    "step-study": step_study,
    "bench-graph": bench_graph,
    "bench-fsil": bench_fsil,
    "bench-fsil-cpu": bench_fsil_cpu,
    "bench-fsil-cluster": bench_fsil_cluster,
    "bench-view": bench_view,
    "bench-grid": bench_grid,
    "bench-mc-check": bench_mc_check,
    "mc-check-defaults": mc_check_defaults,
    "bench-compare": bench_compare,
    "bench-compare-structure": lambda: bench_compare("benchmarks/results_compare_structure.json"),
    "bench-compare-overhead": lambda: bench_compare("benchmarks/results_compare_overhead.json"),
    "bench-compare-kernel": lambda: bench_compare("benchmarks/results_compare_kernel.json"),
    "config": config,
    "presets": presets,
    "fsil-montecarlo": fsil_montecarlo,
    "commands": docs_commands.command_index,
    "command-reference": docs_commands.command_reference,
}


def blocks(text: str) -> list[tuple[str, str]]:
    """(name, body) of every generated block in a Markdown text."""
    return [(m.group(2), m.group(3)) for m in BLOCK.finditer(text)]


def rerender(text: str) -> str:
    def sub(m: re.Match) -> str:
        name = m.group(2)
        if name not in RENDERERS:
            raise KeyError(f"unknown results block '{name}'")
        return m.group(1) + RENDERERS[name]() + m.group(4)

    return BLOCK.sub(sub, text)


def stale_blocks() -> list[str]:
    """'file: block' for every block whose text differs from its results file."""
    out = []
    for path in DOCS:
        for name, body in blocks(path.read_text()):
            if name not in RENDERERS or RENDERERS[name]() != body:
                out.append(f"{path.relative_to(ROOT)}: {name}")
    return out


def prose(text: str) -> str:
    """The text with every generated block's body blanked (line numbers kept)."""
    return BLOCK.sub(lambda m: m.group(1) + re.sub(r"[^\n]", "", m.group(3)) + m.group(4), text)


def unknown_options() -> list[str]:
    """'file:line: `command --option`' for each option the prose of the docs gives a command
    whose parser lacks it (the generated blocks are the parsers' own text)."""
    texts = {str(p.relative_to(ROOT)): prose(p.read_text()) for p in DOCS}
    return docs_commands.unknown_options(texts)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", action="store_true", help="re-render every block in place")
    g.add_argument("--check", action="store_true", help="exit 1 if a block is stale")
    args = ap.parse_args(argv)
    if args.write:
        for path in DOCS:
            text = path.read_text()
            new = rerender(text)
            if new != text:
                path.write_text(new)
                print(f"updated {path.relative_to(ROOT)}")
        return 0
    stale = stale_blocks()
    for s in stale:
        print(f"stale: {s}", file=sys.stderr)
    unknown = unknown_options()
    for u in unknown:
        print(f"no such option: {u}", file=sys.stderr)
    return 1 if stale or unknown else 0


if __name__ == "__main__":
    raise SystemExit(main())
