"""Bad input to the core commands (simulate, trim, grid, montecarlo) is refused clearly before any
work (exit 2, naming the option, key or file, nothing written), a failing flight software is an
error of the command (exit 1), never a stored failure nor an "internal error", and scenarios of a
suite are addressed as SUITE.yaml::NAME."""

import json
import math
import os
import re
import sqlite3
import subprocess
import sys
import time

import pytest

from sim_core import config as C
from sim_core.cli import main
from sim_core.config import ConfigError, declared_keys, load_config, parse_set
from sim_core.interface.names import FAILURE, MARGIN_NAMES
from sim_core.robustness.runner import sensitivity_jobs
from sim_core.robustness.store import RunRecord, Store
from sim_core.scenario import load_scenario_ref, load_suite

DECLARED = {key: s for key, _, s in declared_keys()}
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _cli(*args, timeout=240):
    """mars-deploy in a subprocess (a command that would run for ever fails on the timeout)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([ROOT, env.get("PYTHONPATH", "")])
    return subprocess.run(
        [sys.executable, "-m", "sim_core.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


def _refused(err: str, *needles: str) -> None:
    assert "internal error" not in err, err
    for n in needles:
        assert n in err, err


# ---- 1. absurd times and sizes ---------------------------------------------------------------------
TIME_KEYS = (
    "deployment.T_SR",
    "deployment.T_SL",
    "simulation.duration_after_last_release_s",
    "flight_software.max_time_s",
    "flight_software.closed_loop.margin_s",
    "flight_software.closed_loop.timeout_s",
    "actuators.latency_s",
    "actuators.jitter_s",
    "faults.release_right.late_s",
    "faults.release_left.late_s",
)


@pytest.mark.parametrize("key", TIME_KEYS)
def test_every_time_that_lengthens_a_run_is_bounded_with_its_reason(key):
    s = DECLARED[key]
    assert s.le is not None and s.le <= C.MAX_RUN_S, key
    assert "tens of seconds of flight is the most that means anything" in s.doc, key
    with pytest.raises(ConfigError, match=re.escape(f"config key '{key}' must lie in")):
        load_config(overrides={key: 1.0e6})
    assert load_config(overrides={key: s.le}) is not None  # the bound itself is admitted


def test_sensor_rate_and_output_interval_are_bounded():
    s = DECLARED["sensors.rate_hz"]
    assert s.le == C.MAX_SENSOR_RATE_HZ and "BMI088" in s.doc
    with pytest.raises(ConfigError, match=r"'sensors\.rate_hz' must lie in \(0, 2000\]"):
        load_config(overrides={"sensors.rate_hz": 1.0e9})
    with pytest.raises(ConfigError, match=r"'output\.dt_s' must be 0 \(every step\) or >= 0.0001"):
        load_config(overrides={"output.dt_s": 1.0e-9})
    assert load_config(overrides={"output.dt_s": 0.0}).output.dt_s == 0.0


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["simulate", "--t-sr", "1e12"], "'deployment.T_SR' must lie in [0, 30]"),
        (
            ["simulate", "--set", "simulation.duration_after_last_release_s=1.0e+6"],
            "'simulation.duration_after_last_release_s' must lie in (0, 30]",
        ),
        (["grid", "--F", "0:1.5:1000000", "--out", "{d}"], "--F: 1000000 values"),
        (["grid", "--F", "0:1.5:1000", "--out", "{d}"], "--F x --t-sr: 1000 x 21 = 21000"),
        (["grid", "--t-sr", "0:1e6:3", "--out", "{d}"], "--t-sr: config key 'deployment.T_SR'"),
        (["montecarlo", "--samples", "100000000", "--out", "{d}"], "--samples must lie in"),
        (["grid", "--workers", "100000", "--out", "{d}"], "--workers must lie in"),
    ],
)
def test_absurd_sizes_are_refused_at_once(args, needle, tmp_path):
    d = tmp_path / "store"
    r = _cli(*[a.replace("{d}", str(d)) for a in args])
    assert r.returncode == 2, r.stderr
    _refused(r.stderr, needle)
    assert not d.exists()


# ---- 2. a broken sequencer in grid and montecarlo --------------------------------------------------
BOOM = """from sim_core.sequencers import FixedDelay


class Boom(FixedDelay):
    def step(self, frame):
        if frame.t >= 0.5:
            raise ZeroDivisionError("no wing today")
        return super().step(frame)
"""


def _boom(tmp_path, monkeypatch, module: str) -> str:
    """A scenario whose user sequencer raises in step (at line 7 of its module)."""
    (tmp_path / f"{module}.py").write_text(BOOM)
    monkeypatch.chdir(tmp_path)
    p = tmp_path / "boom.yaml"
    p.write_text(f"name: boom\nsequencer: {module}:Boom\n")
    return str(p)


def _stored(d) -> list[tuple]:
    db = sqlite3.connect(os.path.join(d, "results.sqlite"))
    rows = db.execute("SELECT run_key, status, failure_reason FROM runs").fetchall()
    db.close()
    return rows


@pytest.mark.parametrize("command", ["grid", "montecarlo"])
def test_a_sequencer_that_is_not_there_is_bad_input_before_the_store(command, tmp_path, capsys):
    p = tmp_path / "nomod.yaml"
    p.write_text("name: nomod\nsequencer: nomodule:X\n")
    extra = ["--F", "0.7", "--t-sr", "1.0"] if command == "grid" else ["--samples", "2"]
    d = tmp_path / "store"
    rc = main([command, *extra, "--scenario", str(p), "--workers", "1", "--out", str(d)])
    assert rc == 2
    _refused(capsys.readouterr().err, "flight_software.sequencer", "no module named 'nomodule'")
    assert not d.exists()


@pytest.mark.parametrize(
    ("command", "workers"), [("grid", "1"), ("grid", "2"), ("montecarlo", "2")]
)
def test_a_raising_sequencer_is_an_error_of_the_command_never_a_stored_failure(
    command, workers, tmp_path, monkeypatch, capsys
):
    module = f"boom_{command}_{workers}"
    p = _boom(tmp_path, monkeypatch, module)
    extra = ["--F", "0.7,0.8", "--t-sr", "1.0"] if command == "grid" else ["--samples", "2"]
    d = tmp_path / "store"
    rc = main([command, *extra, "--scenario", p, "--workers", workers, "--out", str(d)])
    assert rc == 1
    err = capsys.readouterr().err
    _refused(
        err,
        f"mars-deploy: error: flight software '{module}:Boom'",
        "ZeroDivisionError: no wing today",
        f"{module}.py:7 in step",
    )
    assert not [r for r in _stored(d) if r[1] == FAILURE]  # nothing stored as a physical failure


def test_simulate_with_a_raising_sequencer_is_an_error_naming_it(tmp_path, monkeypatch, capsys):
    p = _boom(tmp_path, monkeypatch, "boom_simulate")
    out = tmp_path / "run"
    assert main(["simulate", "--scenario", p, "--out", str(out)]) == 1
    err = capsys.readouterr().err
    _refused(
        err,
        "mars-deploy: error: flight software 'boom_simulate:Boom' step at t = ",
        "ZeroDivisionError: no wing today",
        "boom_simulate.py:7 in step",
    )
    assert not out.exists()


def test_a_stored_run_without_margins_is_read_as_nan_and_reported(tmp_path, cfg, capsys):
    """A crashed run is stored with NaN margins, which SQLite keeps as NULL: read back they are
    NaN (never None), and the report and Monte Carlo analysis of such a store work."""
    d = tmp_path / "store"
    store = Store(d, cfg)
    with store.db:
        store.set_meta("grid", json.dumps({"F": [0.7], "T_SR": [1.0]}))
    crashed = [
        RunRecord(
            j.run_key,
            j.kind,
            j.F,
            j.T_SR,
            j.dispersion,
            j.side,
            j.seed,
            j.inputs,
            FAILURE,
            "simulation error: FloatingPointError: overflow",
            dict.fromkeys(MARGIN_NAMES, math.nan),
            {"right": None, "left": None},
            {},
            0.01,
        )
        for j in sensitivity_jobs(cfg, 0.7, 1.0)
    ]
    store.add(crashed)
    (rec, *_) = store.records()
    assert all(isinstance(v, float) and math.isnan(v) for v in rec.margins.values())
    store.close()
    assert main(["grid", "report", str(d)]) == 0
    assert "paper's choice F=0.7, T_SR=1 s: n_min_total -inf" in capsys.readouterr().out


def test_report_of_an_unfinished_grid_says_so(tmp_path, cfg, capsys):
    d = tmp_path / "store"
    store = Store(d, cfg)
    with store.db:
        store.set_meta("grid", json.dumps({"F": [0.7, 0.8], "T_SR": [1.0]}))
    store.close()
    assert main(["grid", "report", str(d)]) == 2
    _refused(capsys.readouterr().err, "lacks runs of its grid", "run the same grid again")


# ---- 3. user errors that were shown as internal errors ---------------------------------------------
@pytest.fixture()
def a_file(tmp_path):
    f = tmp_path / "a_file"
    f.write_text("x")
    return str(f)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["simulate", "--out", "{file}"], "--out: '{file}' exists and is not a directory"),
        (["simulate", "--out", "/proc/marsdeploy"], "--out: cannot write under '/proc'"),
        (["simulate", "--out", "/sys/marsdeploy"], "--out: cannot write under '/sys'"),
        (["simulate", "--mcap", "{dir}"], "--mcap: '{dir}' is a directory"),
        (["simulate", "--mcap", "/proc/run.mcap"], "--mcap: cannot write under '/proc'"),
        (["simulate", "--mcap", "/sys/run.mcap"], "--mcap: cannot write under '/sys'"),
        (["grid", "--out", "{file}"], "--out: '{file}' exists and is not a directory"),
        (["grid", "--out", "/proc/grid"], "--out: cannot write under '/proc'"),
        (["montecarlo", "--samples", "2", "--out", "{file}"], "--out: '{file}' exists"),
        (["montecarlo", "--samples", "2", "--out", "/sys/mc"], "--out: cannot write under"),
        (["montecarlo", "--samples", "2", "--seed", "-1", "--out", "{dir}/mc"], "--seed"),
        (["grid", "--scheduler", "bogus", "--out", "{dir}/g"], "--scheduler: 'bogus' is not"),
        (["grid", "--scheduler", "http://x:1", "--out", "{dir}/g"], "--scheduler: 'http://x:1'"),
    ],
)
def test_user_errors_exit_2_naming_the_option(args, needle, a_file, tmp_path, capsys):
    def fill(text: str) -> str:
        return text.replace("{file}", a_file).replace("{dir}", str(tmp_path))

    before = sorted(os.listdir(tmp_path))
    assert main([fill(a) for a in args]) == 2
    _refused(capsys.readouterr().err, fill(needle))
    assert sorted(os.listdir(tmp_path)) == before  # nothing written


def test_an_unreachable_scheduler_is_named_before_the_store(tmp_path, capsys):
    d = tmp_path / "g"
    address = "tcp://127.0.0.1:9"  # the discard port: nobody listens
    assert (
        main(["grid", "--F", "0.7", "--t-sr", "1.0", "--scheduler", address, "--out", str(d)]) == 2
    )
    _refused(capsys.readouterr().err, f"--scheduler: cannot reach a scheduler at '{address}'")
    assert not d.exists()


def test_a_corrupt_store_is_named(tmp_path, capsys):
    d = tmp_path / "store"
    d.mkdir()
    (d / "results.sqlite").write_bytes(b"not a database " * 100)
    assert main(["grid", "--F", "0.7", "--t-sr", "1.0", "--out", str(d)]) == 2
    _refused(capsys.readouterr().err, f"'{d / 'results.sqlite'}' is not a results store")
    assert sorted(os.listdir(d)) == ["results.sqlite"]


@pytest.mark.parametrize(
    ("option", "name"), [("--config", "cfg.yaml"), ("--scenario", "scenario.yaml")]
)
def test_a_file_that_is_not_utf8_is_named(option, name, tmp_path, capsys):
    p = tmp_path / name
    p.write_bytes(b"deployment:\n  F: 0.5 # \xe9t\xe9\n")
    assert main(["simulate", option, str(p)]) == 2
    _refused(capsys.readouterr().err, f"{option}: '{p}' is not UTF-8 text")


def test_a_suite_file_that_is_not_utf8_or_missing_is_named_as_the_suite(tmp_path):
    p = tmp_path / "suite.yaml"
    p.write_bytes(b"scenarios:\n  - {name: caf\xe9}\n")
    with pytest.raises(ConfigError, match=re.escape(f"suite file: '{p}' is not UTF-8 text")):
        load_suite(p)
    missing = tmp_path / "missing.yaml"
    with pytest.raises(ConfigError) as exc:
        load_suite(missing)
    assert str(exc.value).startswith(f"suite file: cannot read '{missing}'")
    assert "--scenario" not in str(exc.value)


def test_trim_without_a_solution_is_a_clear_error(capsys):
    assert main(["trim", "--set", "aero.enabled=false"]) == 1
    _refused(capsys.readouterr().err, "mars-deploy: error: trim: no steady deployed glide")


def test_numbers_with_an_exponent_and_no_dot_are_floats_everywhere(tmp_path, cfg):
    cfg_file = tmp_path / "cfg.yaml"
    cfg_file.write_text("gust:\n  speed_mps: 2e1\nintegrator: {rtol: 1e-7, atol: 1.0e6}\n")
    c = load_config(cfg_file)
    assert c.gust.speed_mps == 20.0 and c.integrator.rtol == 1e-7 and c.integrator.atol == 1e6
    assert parse_set(["integrator.rtol=1e-9", "deployment.F=7E-1"]) == {
        "integrator.rtol": 1e-9,
        "deployment.F": 0.7,
    }
    sc = tmp_path / "s.yaml"
    sc.write_text("name: s\nconfig: {gust.speed_mps: 3e1, integrator.atol: 1e-7}\n")
    assert load_scenario_ref(str(sc)).config(cfg).gust.speed_mps == 30.0
    suite = tmp_path / "suite.yaml"
    suite.write_text(
        "defaults: {config: {integrator.rtol: 1e-7}}\nscenarios:\n  - {name: a, config: "
        "{gust.speed_mps: 1e1}}\n"
    )
    (a,) = load_suite(suite)
    c = a.config(cfg)
    assert c.integrator.rtol == 1e-7 and c.gust.speed_mps == 10.0
    assert C.load_yaml("[12, 1_000, 0x1F, e9, 1e]") == [12, 1000, 31, "e9", "1e"]  # not floats


# ---- 4. one scenario of a suite ---------------------------------------------------------------------
SUITE = """defaults: {config: {gust.speed_mps: 0.0}, expect: {status: success}}
scenarios:
  - {name: calm}
  - {name: stuck_right, config: {faults.release_right.kind: stuck}, expect: {status: failure}}
"""


@pytest.fixture()
def suite(tmp_path):
    p = tmp_path / "suite.yaml"
    p.write_text(SUITE)
    return str(p)


def test_simulate_runs_one_scenario_of_a_suite(suite, capsys):
    assert main(["simulate", "--scenario", f"{suite}::stuck_right", "--json"]) == 0
    cap = capsys.readouterr()
    d = json.loads(cap.out)
    assert d["status"] == "failure" and "right wing not locked" in d["failure_reason"]
    assert "scenario stuck_right: expectation met" in cap.err
    # the defaults are merged: the calm scenario meets its expected success in still air
    assert main(["simulate", "--scenario", f"{suite}::calm", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["status"] == "success"


@pytest.mark.parametrize(
    ("ref", "needle"),
    [
        ("{s}", "'{s}' is a suite of 2 scenarios; name one as '{s}::NAME' (its scenarios: calm, "),
        ("{s}::windy", "suite '{s}' has no scenario 'windy' (its scenarios: calm, stuck_right)"),
        ("{s}::", "suite '{s}' has no scenario '' (its scenarios: calm, stuck_right)"),
        ("{s}x::calm", "cannot read '{s}x'"),
    ],
)
def test_a_suite_without_a_scenario_name_lists_its_scenarios(ref, needle, suite, capsys):
    assert main(["simulate", "--scenario", ref.replace("{s}", suite)]) == 2
    _refused(capsys.readouterr().err, "--scenario: " + needle.replace("{s}", suite))


def test_grid_and_montecarlo_take_a_scenario_of_a_suite(suite, tmp_path, capsys):
    ref = f"{suite}::stuck_right"
    d = tmp_path / "g"
    grid = ["grid", "--F", "0.7", "--t-sr", "1.0", "--scenario", ref, "--workers", "1"]
    assert main([*grid, "--out", str(d), "--no-report"]) == 0
    stored = Store.open_existing(d).cfg
    assert stored.faults.release_right.kind == "stuck" and stored.gust.speed_mps == 0.0
    m = tmp_path / "m"
    mc = ["montecarlo", "--samples", "1", "--joint", "--scenario", ref, "--workers", "1"]
    assert main([*mc, "--out", str(m), "--json"]) == 0
    assert Store.open_existing(m).cfg.faults.release_right.kind == "stuck"
    assert main(["montecarlo", "--samples", "1", "--scenario", suite, "--out", str(m)]) == 2
    assert "is a suite of 2 scenarios" in capsys.readouterr().err


# ---- 5. the verdict line tells the releases that happened ------------------------------------------
def test_the_verdict_line_gives_the_releases_that_happened(capsys):
    assert main(["simulate", "--sequencer", "closed_loop", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    (right,) = [a["t"] for a in s["flight_software"]["actuations"] if a["wing"] == "right"]
    assert right < 0.9  # the closed loop releases the right wing well before T_SR = 1 s
    assert main(["simulate", "--sequencer", "closed_loop"]) == 0
    line = capsys.readouterr().out
    assert f"released right {right:.3f} s, left 0.000 s" in line
    assert "(configured schedule T_SR 1 s, T_SL 0 s)" in line
    assert "T_SR=1 s" not in line
    assert main(["simulate", "--set", "faults.release_right.kind=stuck"]) == 0
    assert "released right -, left 0.000 s" in capsys.readouterr().out


# ---- unbounded input: every file a command reads is bounded in size, kind and expanded size ----
BOMB = """name: bomb
flight_software:
  params:
    a: &a [x, x, x, x, x, x, x, x, x, x]
    b: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a, *a]
    c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b, *b]
    d: &d [*c, *c, *c, *c, *c, *c, *c, *c, *c, *c]
    e: &e [*d, *d, *d, *d, *d, *d, *d, *d, *d, *d]
    f: &f [*e, *e, *e, *e, *e, *e, *e, *e, *e, *e]
    g: &g [*f, *f, *f, *f, *f, *f, *f, *f, *f, *f]
    h: &h [*g, *g, *g, *g, *g, *g, *g, *g, *g, *g]
    i: [*h, *h, *h, *h, *h, *h, *h, *h, *h, *h]
"""


@pytest.fixture()
def unbounded(tmp_path):
    """A FIFO, an alias bomb (a kB that expands to 10^9 nodes), a 2 MiB config and a tiny suite."""
    fifo = tmp_path / "suite.fifo"
    os.mkfifo(fifo)
    (tmp_path / "bomb.yaml").write_text(BOMB)
    (tmp_path / "bomb_suite.yaml").write_text(
        "scenarios:\n  - " + BOMB.replace("\n", "\n    ").rstrip() + "\n"
    )
    (tmp_path / "big.yaml").write_text("# padding\n" * 220_000)
    (tmp_path / "tiny.yaml").write_text("scenarios:\n  - {name: a}\n")
    return tmp_path


@pytest.mark.parametrize(
    "args, needle",
    [
        (["fsil", "/dev/zero", "--list"], "'/dev/zero' is a device, not a regular file"),
        (
            ["fsil", "{d}/tiny.yaml", "--list", "--config", "/dev/zero"],
            "--config: '/dev/zero' is a device",
        ),
        (["fsil", "{d}/suite.fifo", "--list"], "is a FIFO, not a regular file"),
        (["fsil", "{d}/bomb_suite.yaml", "--list"], "expands to more than 1000000 nodes"),
        (["simulate", "--scenario", "{d}/bomb.yaml"], "expands to more than 1000000 nodes"),
        (["simulate", "--config", "{d}/big.yaml"], "larger than 1 MiB, the most a config file"),
        (["simulate", "--config", "{d}"], "is a directory, not a regular file"),
        (["simulate", "--set", "aero.table_file=/dev/zero"], "'/dev/zero' is not a regular file"),
    ],
)
def test_unbounded_input_is_refused_before_anything_starts(args, needle, unbounded):
    """`fsil /dev/zero` and `--config /dev/zero` once grew to 24 GB, a FIFO blocked for ever and
    a kB alias bomb in flight_software.params ran for minutes: each is exit 2 naming the file and
    what is wrong with it, within seconds, before any run."""
    t0 = time.monotonic()
    out = _cli(*[a.format(d=unbounded) for a in args], timeout=60)
    assert out.returncode == 2, (out.stdout, out.stderr)
    _refused(out.stderr, needle)
    assert time.monotonic() - t0 < 30.0


def test_the_expanded_size_is_counted_without_expanding():
    """A document's size with its aliases expanded is counted on the composed nodes, each
    distinct node once: 10^9 nodes counted in milliseconds; a self-referring one is refused."""
    t0 = time.monotonic()
    with pytest.raises(C.YamlTooLarge, match="more than 1000 nodes"):
        C.load_yaml(BOMB, max_nodes=1000)
    assert time.monotonic() - t0 < 1.0
    # the mapping, its two keys and the list of three counted twice: 9
    assert C.load_yaml("a: &x [1, 2]\nb: *x\n", max_nodes=9) == {"a": [1, 2], "b": [1, 2]}
    with pytest.raises(C.YamlTooLarge):
        C.load_yaml("a: &x [1, 2]\nb: *x\n", max_nodes=8)
    with pytest.raises(C.YamlTooLarge, match="refers to itself"):
        C.load_yaml("&a [*a]\n")
    assert C.load_yaml("") is None


# ---- what a command says when it cannot go on, and what it leaves ----------------------------
def test_a_closed_pipe_ends_quietly():
    """`simulate --json | head -1`, `fsil --list | head -1`: the reader gone, the command ends as a
    shell tool does (128 + SIGPIPE, nothing on standard error), never an internal error."""
    import signal

    for args in (["simulate", "--json"], ["fsil", f"{ROOT}/examples/fsil_suite.yaml", "--list"]):
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join([ROOT, env.get("PYTHONPATH", "")])
        p = subprocess.Popen(
            [sys.executable, "-m", "sim_core.cli", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            env=env,
        )
        p.stdout.close()  # the reader went away before the first line
        err = p.stderr.read().decode()
        assert p.wait(timeout=120) == 128 + signal.SIGPIPE, err
        assert err == "", err


@pytest.fixture()
def full_disk(tmp_path):
    """A 64 kB file system (tmpfs: root, here and in CI)."""
    if os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root")
    d = tmp_path / "full"
    d.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(d)], check=True)
    try:
        yield d
    finally:
        subprocess.run(["umount", str(d)], check=True)


def test_a_full_disk_is_said_and_leaves_nothing_half_written(full_disk):
    """`simulate --mcap` and `--out` on a full disk: exit 1 naming the file and the reason (once
    an internal error), and no half-written recording or table left behind."""
    out = _cli("simulate", "--mcap", str(full_disk / "run.mcap"))
    assert out.returncode == 1
    _refused(out.stderr, f"cannot write '{full_disk / 'run.mcap'}': No space left on device")
    out = _cli("simulate", "--out", str(full_disk / "o"))
    assert out.returncode == 1
    _refused(out.stderr, "No space left on device", str(full_disk / "o"))
    left = [p for p in full_disk.rglob("*") if p.is_file()]
    assert left == [], left


def test_a_long_scenario_name_is_refused_at_load(tmp_path):
    """A 300-character name (once accepted by --list, then an internal error: 'File name too
    long'): exit 2 naming the key and the bound; a long legal one is cut in its file names."""
    from marsdeploy_ros.fsil import SAFE_NAME_CHARS, _safe

    from sim_core.scenario import NAME_MAX_CHARS

    s = tmp_path / "s.yaml"
    s.write_text("scenarios:\n  - {name: " + "n" * 300 + "}\n")
    for args in (["fsil", str(s), "--list"], ["simulate", "--scenario", f"{s}::{'n' * 300}"]):
        out = _cli(*args)
        assert out.returncode == 2
        _refused(out.stderr, "scenario key 'name' is 300 characters long", str(NAME_MAX_CHARS))
    a, b = _safe("x" * 150 + "a"), _safe("x" * 150 + "b")
    assert len(a) <= SAFE_NAME_CHARS + 9 and a != b


def test_written_files_take_the_umask(tmp_path):
    """The tables a command writes (atomically, through a temporary file whose own mode is
    0600) get the mode a plain write would: 0644 under umask 022."""
    from sim_core.fileio import write_files_atomically

    old = os.umask(0o022)
    try:
        write_files_atomically(tmp_path, {"a.txt": "x"})
    finally:
        os.umask(old)
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == 0o644


def test_rerun_failed_names_what_it_cannot_rerun(tmp_path):
    """--rerun-failed after the failing scenario was renamed: exit 2 naming it (once "nothing to
    rerun" and exit 0); a record that is not fsil's: exit 2 naming the file (once taken for no
    earlier run)."""
    from marsdeploy_ros.fsil import LAST_FAILED

    s = tmp_path / "s.yaml"
    s.write_text("scenarios:\n  - {name: renamed}\n  - {name: b}\n")
    cache = tmp_path / "cache"
    cache.mkdir()
    (cache / LAST_FAILED).write_text(json.dumps({str(s.resolve()): ["old_name"]}))
    out = _cli("fsil", str(s), "--rerun-failed", "--cache-dir", str(cache))
    assert out.returncode == 2
    _refused(out.stderr, "failed old_name, which the suite no longer has", "renamed, b")
    (cache / LAST_FAILED).write_text("{not json")
    out = _cli("fsil", str(s), "--rerun-failed", "--cache-dir", str(cache))
    assert out.returncode == 2
    _refused(out.stderr, f"'{cache / LAST_FAILED}' is not fsil's record of the last runs")
