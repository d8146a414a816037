"""Mutation check: plant known mistakes in sim_core, one at a time, and make sure a test fails.

Each mutant below replaces one exact piece of text in a copy of the project (``sim_core``,
``tests``, ``pyproject.toml`` in a temporary directory) and runs the fast physics and evaluation
tests against that copy. A mutant that no test kills is a blind spot of the suite; the check fails
naming every survivor. A mutant whose text is no longer in the source fails the check too (the
list must follow the code). The unmutated copy runs first and must pass.

Usage: ``python tools/mutation_check.py [--jobs N] [--only NAME ...] [--list]``; exit 0 when every
mutant is killed, 1 when any survives or no longer applies, 2 for bad arguments.
A mutant compiles afresh only the numba kernels that can see its text (kernel_dependents: the
module's own and every kernel that reaches a name of it, through the import graph); every other
kernel, and every kernel for a data file or a module no kernel reads, is the one compiled from the
unmutated sources: once, by the unmutated run (its tests ``--jobs`` processes at a time), and
relocated to each slot's copy (relocated_kernels). Mutants run ``--jobs`` at a time, each against
the tests that see its file first (FIRST_TESTS), then the rest.
"""

from __future__ import annotations

import argparse
import ast
import os
import queue
import re
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# The fast tests: the physics, the evaluation, the hand derivations and the configuration's
# declarations; no ROS, no processes.
FAST_TESTS = [
    "tests/test_hand_derivations.py",
    "tests/test_evaluation.py",
    "tests/test_environment.py",
    "tests/test_trim_and_data.py",
    "tests/test_physics.py",
    "tests/test_stepping.py",
    "tests/test_pinocchio.py",
    "tests/test_mujoco.py",
    "tests/test_config.py",
    "tests/test_flight_software.py",
    "tests/test_sampling.py",  # the graph's peak hold against simulate (last: the slowest)
]
# The tests that see a file's mistakes first: a mutant of the file runs against them, and only
# when none fails against the rest of FAST_TESTS. A mutant is killed or survives exactly as it
# would against FAST_TESTS in one run (a survivor has passed every one of them); the first pass
# only puts the likeliest killers, and their imports, before the slow rest.
FIRST_TESTS = {
    "sim_core/dynamics.py": ["tests/test_hand_derivations.py"],
    "sim_core/model.py": ["tests/test_hand_derivations.py"],
    "sim_core/environment.py": ["tests/test_hand_derivations.py", "tests/test_environment.py"],
    "sim_core/evaluation.py": [
        "tests/test_hand_derivations.py",
        "tests/test_evaluation.py",
        "tests/test_sampling.py",
    ],
    "sim_core/data/defaults.yaml": ["tests/test_hand_derivations.py", "tests/test_config.py"],
    "sim_core/config.py": ["tests/test_config.py"],
    "sim_core/sensors.py": ["tests/test_flight_software.py"],
}
TIMEOUT_S = 600  # per mutant


@dataclass(frozen=True)
class Mutant:
    name: str
    path: str  # relative to the project root
    old: str  # must occur exactly once
    new: str
    what: str


MUTANTS = [
    Mutant("load_factor_sign", "sim_core/dynamics.py",
           "aux[L.A_LOAD_FACTOR_ACCEL] = -f_on_A[2] / (mass[0] * g)",
           "aux[L.A_LOAD_FACTOR_ACCEL] = f_on_A[2] / (mass[0] * g)",
           "the accelerometer load factor with its sign flipped"),
    Mutant("load_factor_mass", "sim_core/dynamics.py",
           "aux[L.A_LOAD_FACTOR_ACCEL] = -f_on_A[2] / (mass[0] * g)",
           "aux[L.A_LOAD_FACTOR_ACCEL] = -f_on_A[2] / (1.1 * mass[0] * g)",
           "the accelerometer load factor divided by 1.1 m_A g"),
    Mutant("load_factor_lift", "sim_core/dynamics.py",
           "lift = F_aero_total[0] * fpmath.sin(alpha_A) - F_aero_total[2] * fpmath.cos(alpha_A)",
           "lift = F_aero_total[0] * fpmath.cos(alpha_A) - F_aero_total[2] * fpmath.sin(alpha_A)",
           "the lift load factor resolved about the wrong axis"),
    Mutant("absorber_engagement", "sim_core/dynamics.py",
           "return -c_max * fpmath.pow(x, P[o + L.H_ABS_EXP]) * theta_dot",
           "return -c_max * x * theta_dot",
           "the absorber's progression exponent ignored"),
    Mutant("absorber_sign", "sim_core/dynamics.py",
           "return -c_max * fpmath.pow(x, P[o + L.H_ABS_EXP]) * theta_dot",
           "return c_max * fpmath.pow(x, P[o + L.H_ABS_EXP]) * theta_dot",
           "the absorber pushing the stroke instead of braking it"),
    Mutant("latch_stiffness", "sim_core/model.py",
           "P[o + L.H_K_LATCH] = kl", "P[o + L.H_K_LATCH] = 1.1 * kl",
           "the latch 10 % stiffer than configured"),
    Mutant("gust_profile", "sim_core/environment.py",
           "return 0.5 * (1.0 - fpmath.cos(math.pi * fallen / H))",
           "return 0.5 * (1.0 - fpmath.cos(math.pi * fallen / (2.0 * H)))",
           "the 1-cos gust stretched to twice its gradient distance"),
    Mutant("load_factor_aero_sign", "sim_core/dynamics.py",
           "aux[L.A_LOAD_FACTOR_AERO] = -F_aero_total[2] / (m_total * g)",
           "aux[L.A_LOAD_FACTOR_AERO] = F_aero_total[2] / (m_total * g)",
           "the aerodynamic load factor with its sign flipped"),
    Mutant("F_ZAw_sign", "sim_core/dynamics.py",
           "F_zaw = -vec.dot(f, zp)", "F_zaw = vec.dot(f, zp)",
           "F_ZAw of Eq. (15) downward instead of upward"),
    Mutant("hinge_moment_sign", "sim_core/dynamics.py",
           "work[L.W_M_HINGE + j] = th_h[0]", "work[L.W_M_HINGE + j] = -th_h[0]",
           "both hinge reaction moments with the opposite sign convention"),
    Mutant("eq15_factor", "sim_core/dynamics.py",
           "bend = F_zaw * P[L.P_B_A] / 8.0", "bend = F_zaw * P[L.P_B_A] / 4.0",
           "Eq. (15) with b_A / 4 instead of b_A / 8"),
    Mutant("eq15_hinge_term_sign", "sim_core/dynamics.py",
           "math.copysign(min(abs(M_h[0]), abs(M_h[1])), M_h[0])",
           "math.copysign(min(abs(M_h[0]), abs(M_h[1])), M_h[1])",
           "Eq. (15)'s hinge term signed by M_hinge_C instead of M_hinge_B"),
    Mutant("eq1_factor", "sim_core/model.py",
           "S_out * g.span_outer_m * cfg.aero.C_L_W_max / 2.0",
           "S_out * g.span_outer_m * cfg.aero.C_L_W_max / 1.0",
           "Eq. (1) without its factor 1/2"),
    Mutant("spring_torque", "sim_core/model.py",
           "P[o + L.H_T_DEPLOY] = Td", "P[o + L.H_T_DEPLOY] = 1.1 * Td",
           "the spring torque 10 % above F T_aero"),
    Mutant("tail_incidence_sign", "sim_core/model.py",
           "i_t = math.radians(ht.incidence_deg)", "i_t = -math.radians(ht.incidence_deg)",
           "the horizontal-tail incidence leading edge up"),
    Mutant("eq14_factor", "sim_core/evaluation.py",
           "n_limit * m_total * g * b_out * b_out / (2.0 * b)",
           "n_limit * m_total * g * b_out * b_out / (3.0 * b)",
           "Eq. (14) with 3 b in the denominator"),
    Mutant("evaluated_hinge_sign", "sim_core/evaluation.py",
           "np.maximum(M_hinge_B, -np.asarray(M_hinge_C))",
           "np.maximum(M_hinge_B, np.asarray(M_hinge_C))",
           "the evaluated hinge moment ignoring the left hinge's sign (Sec. 5.2)"),
    Mutant("eq13_lower", "sim_core/evaluation.py",
           "parts.append(lowest - low)", "parts.append(low - lowest)",
           "Eq. (13)'s lower margin reversed"),
    Mutant("cause_horizon_exclusive", "sim_core/evaluation.py",
           "if moving and time_to_lock(end[\"theta_deg\"], rate) <= rule.lock_horizon_s:",
           "if moving and time_to_lock(end[\"theta_deg\"], rate) < rule.lock_horizon_s:",
           "a wing exactly at the lock horizon counted held by the air"),
    Mutant("cause_precedence", "sim_core/evaluation.py",
           "WING_CAUSES = (NOT_RELEASED, HELD_BY_AIR, STILL_MOVING)",
           "WING_CAUSES = (NOT_RELEASED, STILL_MOVING, HELD_BY_AIR)",
           "a run with one wing held and one still moving called still moving"),
    Mutant("lock_slack_first_lock", "sim_core/evaluation.py",
           "return float(t_end - max(times))", "return float(t_end - min(times))",
           "the lock slack measured from the first lock instead of the last"),
    Mutant("gust_sign", "sim_core/environment.py",
           "np.array([0.0, -float(speed_mps), 0.0])", "np.array([0.0, float(speed_mps), 0.0])",
           "the gust from the left-wing side"),
    Mutant("gust_amplitude", "sim_core/environment.py",
           "np.array([0.0, -float(speed_mps), 0.0])",
           "np.array([0.0, -1.1 * float(speed_mps), 0.0])",
           "the gust 10 % stronger than configured"),
    Mutant("atmosphere_kelvin", "sim_core/environment.py",
           "T_k = T_c + 273.1", "T_k = T_c + 263.1",
           "the atmosphere fit's Kelvin offset off by 10 K"),
    Mutant("gravity_law", "sim_core/environment.py",
           "return P[P_G0] * s * s", "return P[P_G0] * s",
           "gravity falling off as 1/r instead of 1/r^2"),
    Mutant("limit_bending_max", "sim_core/data/defaults.yaml",
           "bending_max_Nm: 26.0", "bending_max_Nm: 20.0",
           "the upper bending limit 20 instead of 26 N m"),
    Mutant("limit_load_factor", "sim_core/data/defaults.yaml",
           "load_factor_max: 5.0", "load_factor_max: 6.0",
           "the upper load-factor limit 6 instead of 5"),
    Mutant("limit_load_factor_min", "sim_core/data/defaults.yaml",
           "load_factor_min: -3.0", "load_factor_min: -4.0",
           "the lower load-factor limit -4 instead of -3"),
    Mutant("limit_hinge", "sim_core/data/defaults.yaml",
           "hinge_moment_max_Nm: 18.0", "hinge_moment_max_Nm: 20.0",
           "the hinge-moment limit 20 instead of 18 N m"),
    Mutant("mass_A", "sim_core/data/defaults.yaml",
           "mass_kg: 4.3 ", "mass_kg: 4.73 ", "body A 10 % heavier"),
    Mutant("mass_wing", "sim_core/data/defaults.yaml",
           "mass_kg: 0.16\n    cg_m: [0.2, 0.80", "mass_kg: 0.176\n    cg_m: [0.2, 0.80",
           "the right wing 10 % heavier"),
    Mutant("hinge_line", "sim_core/data/defaults.yaml",
           "right_y_m: 0.40 ", "right_y_m: 0.44 ", "the right hinge line 4 cm outboard"),
    Mutant("inertia_xz_sign", "sim_core/data/defaults.yaml",
           "xz: -0.088 ", "xz: 0.088 ", "Table 3's I_XZ with the opposite sign"),
    Mutant("tail_area", "sim_core/data/defaults.yaml",
           "area_m2: 0.233 ", "area_m2: 0.256 ", "the horizontal tail 10 % larger"),
    Mutant("bound_exclusive", "sim_core/config.py",
           '_COMPARE = {">": operator.gt,', '_COMPARE = {">": operator.ge,',
           "exclusive lower bounds (gt) admitting the bound itself"),
    Mutant("mass_bound_dropped", "sim_core/config.py",
           'mass_kg: float = spec("kg", "Table 3", gt=0)\n    cg_m',
           'mass_kg: float = spec("kg", "Table 3")\n    cg_m',
           "a body's mass no longer declared positive"),
    Mutant("imu_gravity_sign", "sim_core/sensors.py",
           "return acc - g * g_vec", "return acc + g * g_vec",
           "the accelerometer reading gravity-included acceleration instead of specific force"),
    Mutant("latch_travel", "sim_core/sensors.py",
           "latch = theta >= self.latch_from", "latch = theta > self.latch_from + 1e-6",
           "the latch switch closing later than its stated travel"),
    Mutant("noise_per_sample", "sim_core/sensors.py",
           "* 1e-6 * G_UNIT * math.sqrt(rate)", "* 1e-6 * G_UNIT * math.sqrt(rate / 2)",
           "the accelerometer's white noise sampled at half the configured bandwidth"),
    Mutant("atmosphere_pressure", "sim_core/data/defaults.yaml",
           "p0_kPa: 0.699", "p0_kPa: 0.769", "the surface pressure 10 % high"),
    Mutant("peak_hold_start", "sim_core/evaluation.py",
           "return slice(max(i0 - 2, 0), i1)",
           "return slice(i0, i1)",
           "the graph's peak hold leaving out the steps that end at the previous sample"),
]  # fmt: skip


def copy_project(dest: Path) -> None:
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".pytest_cache")
    shutil.copytree(ROOT / "sim_core", dest / "sim_core", ignore=ignore)
    shutil.copytree(ROOT / "tests", dest / "tests", ignore=ignore)
    shutil.copytree(ROOT / "examples", dest / "examples", ignore=ignore)  # the example suite
    # the third study's record names the default preset (tests/test_config.py checks it)
    shutil.copytree(ROOT / "docs" / "results", dest / "docs" / "results", ignore=ignore)
    shutil.copy2(ROOT / "pyproject.toml", dest / "pyproject.toml")


def apply(m: Mutant, dest: Path) -> None:
    p = dest / m.path
    text = p.read_text()
    n = text.count(m.old)
    if n != 1:
        raise LookupError(f"mutant {m.name}: expected the text once in {m.path}, found {n}")
    p.write_text(text.replace(m.old, m.new))


def run_tests(
    dest: Path, tests: list[str] | None = None, cache: Path | None = None
) -> tuple[bool, str, float]:
    """Run ``tests`` (default: every fast test) in a copy, compiled kernels from ``cache``
    (default: the copy's own, compiled from its source); (passed, first failing test or '',
    wall s)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(dest)
    env["NUMBA_CACHE_DIR"] = str(cache or dest / ".numba_cache")
    env.pop("PYTEST_ADDOPTS", None)
    tests = [t for t in (tests or FAST_TESTS) if (dest / t).exists()]
    cmd = [
        sys.executable,
        "-m",
        "pytest",
        "-x",
        "-q",
        "-rf",
        "-p",
        "no:cacheprovider",
        "-o",
        "addopts=",
        *tests,
    ]
    t0 = time.monotonic()
    try:
        out = subprocess.run(
            cmd, cwd=dest, env=env, capture_output=True, text=True, timeout=TIMEOUT_S
        )
    except subprocess.TimeoutExpired:
        return False, f"timeout after {TIMEOUT_S} s", time.monotonic() - t0
    wall = time.monotonic() - t0
    if out.returncode == 0:
        return True, "", wall
    failed = re.findall(r"^FAILED (\S+)", out.stdout, re.M)
    errors = re.findall(r"^ERROR (\S+)", out.stdout, re.M)
    tail = (out.stdout.strip().splitlines() or ["(no output)"])[-1]
    return False, (failed or errors or [tail])[0], wall


def check_import_location(dest: Path) -> None:
    env = dict(os.environ, PYTHONPATH=str(dest), NUMBA_CACHE_DIR=str(dest / ".numba_cache"))
    out = subprocess.run(
        [sys.executable, "-c", "import sim_core; print(sim_core.__file__)"],
        cwd=dest,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    where = Path(out.stdout.strip()).resolve()
    if dest.resolve() not in where.parents:
        raise RuntimeError(f"the copy's tests import sim_core from {where}, not from {dest}")


def _is_kernel(fn: ast.FunctionDef) -> bool:
    """Whether a function is compiled by numba (decorated @njit or @njit(...))."""
    for d in fn.decorator_list:
        target = d.func if isinstance(d, ast.Call) else d
        if isinstance(target, ast.Name) and target.id == "njit":
            return True
        if isinstance(target, ast.Attribute) and target.attr == "njit":
            return True
    return False


def _names(nodes) -> set[str]:
    return {n.id for node in nodes for n in ast.walk(node) if isinstance(n, ast.Name)}


def kernel_reads(source: str) -> tuple[bool, dict[str, set[str]]]:
    """(whether a module has kernels, {module of sim_core it imports: the names bound from it
    that its kernels can see}). A kernel sees, frozen in its compiled code, every global its body
    names and every global the module's top-level statements compute with (a table made at
    import); a plain function of the module that either names counts with the names in its body.
    The module keys are relative (``dynamics``, ``interface.names``)."""
    tree = ast.parse(source)
    funcs = {n.name: n for n in tree.body if isinstance(n, ast.FunctionDef)}
    kernels = [f for f in funcs.values() if _is_kernel(f)]
    top = [
        n
        for n in tree.body
        if not isinstance(n, ast.FunctionDef | ast.ClassDef | ast.Import | ast.ImportFrom)
    ]
    seen = _names(kernels) | _names(top)
    todo = [n for n in seen if n in funcs and not _is_kernel(funcs[n])]
    while todo:  # the plain functions the kernels or the tables use, and what they name
        more = _names([funcs[todo.pop()]]) - seen
        seen |= more
        todo += [n for n in more if n in funcs and not _is_kernel(funcs[n])]
    reads: dict[str, set[str]] = {}
    for node in tree.body:
        if not isinstance(node, ast.ImportFrom) or node.level != 1:
            continue
        for alias in node.names:
            bound = alias.asname or alias.name
            # from . import fpmath [as F]: the module itself; from .dynamics import rhs: its own
            module = node.module or alias.name
            if bound in seen:
                reads.setdefault(module, set()).add(bound)
    return bool(kernels), reads


def kernel_dependents(project: Path, mutated: str) -> set[str]:
    """The modules of sim_core (file stems of numba's cache entries) whose kernels must be compiled
    afresh when ``mutated`` (a path relative to the project) changes: the file's own, if it has
    kernels, and every module with kernels that sees, directly or through another such module, a
    name of it. Empty for a data file or a module no kernel reads: then every compiled kernel of
    the unmutated sources is the mutant's own. A module without kernels passes a change on when
    its top level computes with a name of the changed one (a constant a kernel may read)."""
    if not mutated.startswith("sim_core/") or not mutated.endswith(".py"):
        return set()
    changed = mutated[len("sim_core/") : -len(".py")].replace("/", ".")
    graph = {}
    for path in sorted((project / "sim_core").glob("*.py")):
        has_kernels, reads = kernel_reads(path.read_text())
        graph[path.stem] = (has_kernels, set(reads))
    stale = {changed} if graph.get(changed, (False, set()))[0] else set()
    reached = {changed}
    grew = True
    while grew:
        grew = False
        for module, (has_kernels, reads) in graph.items():
            if module not in reached and reads & reached:
                reached.add(module)
                if has_kernels:
                    stale.add(module)
                grew = True
    return stale


def mutant_kernels(m: Mutant, slot: Path, project: Path) -> Path:
    """The kernel cache a mutant runs with: the slot's (compiled from the unmutated sources, for
    the same paths) when no kernel sees its text, else a copy of it without the entries of
    kernel_dependents (numba compiles those afresh, from the mutated sources; sim_core keys its
    own cache on every source for the same reason: numba does not see a change in a module that
    a compiled function only calls)."""
    shared = slot / "kernels"
    stale = kernel_dependents(project, m.path)
    if not stale:
        return shared
    own = slot / "kernels-mutant"
    shutil.copytree(shared, own)
    for entry in own.rglob("*.nb[ic]"):
        if entry.name.split(".", 1)[0] in stale:
            entry.unlink()
    return own


def relocated_kernels(cache: Path, project: Path, into: Path, other: Path) -> None:
    """Copy ``cache``, kernels compiled from the sources at ``project``, to ``into`` for the same
    sources at ``other``. numba files a kernel under a folder named by its source directory's
    path (``get_suitable_cache_subpath``) and takes it as fresh by the hash of the source's
    contents, so the entries of one copy are another's once their folders are renamed (those of
    sim_core's directories; any other folder is copied as it is)."""
    from numba.core.caching import UserProvidedCacheLocator

    def folder(directory: Path) -> str:  # the folder numba files a kernel of this directory in
        return UserProvidedCacheLocator.get_suitable_cache_subpath(str(directory / "module.py"))

    renamed = {
        folder(Path(d)): folder(other / Path(d).relative_to(project))
        for d, _, _ in os.walk(project / "sim_core")
    }
    into.mkdir(parents=True, exist_ok=True)
    for entry in cache.iterdir():
        shutil.copytree(entry, into / renamed.get(entry.name, entry.name))


def own_kernels() -> Path:
    """The kernel cache that runs of this checkout fill (pytest's, the commands'): the user's
    NUMBA_CACHE_DIR, else sim_core's folder keyed by its sources (sim_core._numba_cache)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"])
    from sim_core._numba_cache import cache_dir

    return cache_dir()


def run_unmutated(slot: Path, jobs: int) -> tuple[str, bool, str, float]:
    """The unmutated project in ``slot``: it must pass its fast tests, which run ``jobs`` pytest
    processes at a time (groups of about equal time, sharing the slot's kernel cache), and it
    compiles the kernels every mutant starts from (relocated_kernels gives them to the other
    slots)."""
    dest = slot / "project"
    shutil.rmtree(dest, ignore_errors=True)
    copy_project(dest)
    try:
        check_import_location(dest)
        groups = [FAST_TESTS[k::jobs] for k in range(jobs)]
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            runs = list(pool.map(lambda g: run_tests(dest, g, slot / "kernels"), groups))
        why = next((w for ok, w, _ in runs if not ok), "")
        return "(unmutated)", not why, why, max(wall for _, _, wall in runs)
    finally:
        shutil.rmtree(dest, ignore_errors=True)


def run_one(m: Mutant, slot: Path) -> tuple[str, bool, str, float]:
    """One mutant in ``slot``, a folder at a fixed path with its own kernel cache
    (``slot/kernels``, the unmutated project's): a copy made afresh there, the mutant applied,
    the first tests of its file and then, if none failed, the rest of the fast tests, with the
    kernels of mutant_kernels."""
    name = m.name
    dest = slot / "project"
    shutil.rmtree(dest, ignore_errors=True)
    own = slot / "kernels-mutant"
    shutil.rmtree(own, ignore_errors=True)
    try:
        copy_project(dest)
        apply(m, dest)
        cache = mutant_kernels(m, slot, dest)
        first = FIRST_TESTS.get(m.path, [])
        passed, why, wall = run_tests(dest, first or None, cache)
        if passed and first:
            rest = [t for t in FAST_TESTS if t not in first]
            passed, why, more = run_tests(dest, rest, cache)
            wall += more
        return name, passed, why, wall
    except LookupError as exc:
        return name, True, f"NO LONGER APPLIES: {exc}", 0.0
    finally:
        shutil.rmtree(dest, ignore_errors=True)
        shutil.rmtree(own, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 2, help="mutants at a time")
    p.add_argument("--only", nargs="+", metavar="NAME", help="run only these mutants")
    p.add_argument("--list", action="store_true", help="list the mutants and exit")
    args = p.parse_args(argv)
    if args.list:
        for m in MUTANTS:
            print(f"{m.name:24s} {m.path:28s} {m.what}")
        return 0
    names = {m.name for m in MUTANTS}
    unknown = sorted(set(args.only or []) - names)
    if unknown or args.jobs < 1:
        print(
            f"mutation_check: unknown mutant(s) {unknown}"
            if unknown
            else "mutation_check: --jobs must be >= 1",
            file=sys.stderr,
        )
        return 2
    chosen = [m for m in MUTANTS if not args.only or m.name in args.only]
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="marsdeploy-mutation-") as tmp:
        paths = [Path(tmp) / f"slot{k}" for k in range(args.jobs)]
        slots: queue.Queue[Path] = queue.Queue()
        for slot in paths:
            slot.mkdir()
            slots.put(slot)

        def in_a_slot(m: Mutant) -> tuple[str, bool, str, float]:
            slot = slots.get()
            try:
                return run_one(m, slot)
            finally:
                slots.put(slot)

        # the unmutated project first, on every core: it must pass, and it compiles the kernels
        # (those this checkout's runs compiled already, e.g. pytest's before it in `make test`,
        # relocated to it: its sources are this checkout's); each other slot gets them relocated
        seed = own_kernels()
        if seed.is_dir():
            relocated_kernels(seed, ROOT, paths[0] / "kernels", paths[0] / "project")
        name, passed, why, wall = run_unmutated(paths[0], args.jobs)
        print(f"{name:24s} {'passes' if passed else 'FAILS'} ({wall:.1f} s) {why}", flush=True)
        if not passed:
            print("mutation_check: the unmutated project fails its fast tests", file=sys.stderr)
            return 1
        for slot in paths[1:]:
            relocated_kernels(
                paths[0] / "kernels", paths[0] / "project", slot / "kernels", slot / "project"
            )
        survivors, stale = [], []
        with ThreadPoolExecutor(max_workers=args.jobs) as pool:
            for name, passed, why, wall in pool.map(in_a_slot, chosen):
                if why.startswith("NO LONGER APPLIES"):
                    stale.append(name)
                    print(f"{name:24s} {why}", flush=True)
                elif passed:
                    survivors.append(name)
                    print(f"{name:24s} SURVIVED ({wall:.1f} s)", flush=True)
                else:
                    print(f"{name:24s} killed by {why} ({wall:.1f} s)", flush=True)
    total = time.monotonic() - t0
    killed = len(chosen) - len(survivors) - len(stale)
    print(f"{killed} of {len(chosen)} mutants killed in {total:.0f} s")
    if survivors or stale:
        print("mutation_check: survived: " + ", ".join(survivors + stale), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
