"""Rerun: recordings saved headlessly and read back with the Rerun SDK."""

import pytest
from conftest import require

rr = require("rerun")
from rerun.chunk import RrdReader  # noqa: E402

from sim_core.cli import main  # noqa: E402

DEPLOYMENT_ENTITIES = {
    "/world/A",
    "/world/B",
    "/world/C",
    "/world/A/plates",
    "/world/B/plates",
    "/world/C/plates",
    "/world/A/hinge_lines",
    "/world/gust",
    "/world/air_velocity",
    "/body/A/plates",  # the body-frame scene beside the tracked one
    "/body/B",
    "/body/C",
    "/plots/load_factor/load_factor",
    "/plots/load_factor/limit_min__3",
    "/plots/load_factor/limit_max_5",
    "/plots/hinge_moment/m_hinge_b__right",
    "/plots/hinge_moment/m_hinge_c__left",
    "/plots/hinge_moment/limit_max_18_n_m",
    "/plots/bending/m_b_2",
    "/plots/deployment_angle/theta_b__right",
    "/plots/deployment_angle/theta_c__left",
    "/events",
}


def read_rrd(path):
    """{entity: (temporal rows, static rows, (min, max) sim time in s)} and the blueprint count."""
    r = RrdReader(str(path))
    out = {}
    for ch in r.store().stream():
        rows, static, rng = out.get(ch.entity_path, (0, 0, None))
        if ch.is_static:
            static += ch.num_rows
        else:
            rows += ch.num_rows
            if "sim_time" in ch.timeline_names:
                col = ch.to_record_batch().column("sim_time").cast("int64").to_pylist()  # ns
                lo, hi = min(col) * 1e-9, max(col) * 1e-9
                rng = (lo, hi) if rng is None else (min(rng[0], lo), max(rng[1], hi))
        out[ch.entity_path] = (rows, static, rng)
    return out, len(r.blueprints())


@pytest.fixture(scope="module")
def fresh(tmp_path_factory):
    d = tmp_path_factory.mktemp("view")
    assert main(["view", "--save", str(d / "fresh.rrd")]) == 0
    return read_rrd(d / "fresh.rrd")


def test_fresh_deployment_entities_counts_and_times(fresh):
    ents, blueprints = fresh
    assert blueprints == 1
    assert DEPLOYMENT_ENTITIES <= set(ents)
    for b in "ABC":
        rows, _, rng = ents[f"/world/{b}"]
        assert rows == 601  # one pose per 5 ms sample
        assert rng == (0.0, pytest.approx(3.0))
        assert ents[f"/world/{b}/plates"][1] == 1  # static geometry
    assert ents["/plots/load_factor/load_factor"][0] == 601
    assert ents["/plots/load_factor/limit_max_5"][0] == 2  # a line from start to end
    # two releases and two locks (the run succeeds: no limit's first violation)
    assert ents["/events"][0] == 4


@pytest.mark.parametrize("frame", ["body", "inertial"])
def test_other_frames(frame, tmp_path):
    assert main(["view", "--frame", frame, "--save", str(tmp_path / "f.rrd")]) == 0
    ents, _ = read_rrd(tmp_path / "f.rrd")
    assert DEPLOYMENT_ENTITIES <= set(ents)
    if frame == "inertial":
        assert ents["/world/trajectory"][0] > 50


def test_trail_is_bounded(tmp_path):
    """The trail drawn behind A is the last --trail seconds, not the whole 200 m fall."""
    import numpy as np

    path = tmp_path / "t.rrd"
    assert main(["view", "--frame", "inertial", "--trail", "0.2", "--save", str(path)]) == 0
    longest = 0.0
    for ch in RrdReader(str(path)).store().stream():
        if ch.entity_path == "/world/trajectory" and not ch.is_static:
            for strips in ch.to_record_batch().column("LineStrips3D:strips").to_pylist():
                for strip in strips or []:
                    pts = np.array(strip, float)
                    longest = max(longest, float(np.linalg.norm(pts[-1] - pts[0])))
    assert 5.0 < longest < 0.2 * 80.0  # at most 0.2 s at the fall's speed (< 80 m/s)


def test_from_run_dir_and_mcap_match_the_fresh_one(tmp_path, fresh):
    assert (
        main(["simulate", "--out", str(tmp_path / "run"), "--mcap", str(tmp_path / "r.mcap")]) == 0
    )
    for args in (["--run", str(tmp_path / "run")], ["--mcap", str(tmp_path / "r.mcap")]):
        assert main(["view", *args, "--save", str(tmp_path / "x.rrd")]) == 0
        ents, _ = read_rrd(tmp_path / "x.rrd")
        assert DEPLOYMENT_ENTITIES <= set(ents)
        assert ents["/world/B"][0] == fresh[0]["/world/B"][0]
        assert ents["/events"][0] == 4


def test_limit_violations_are_events(tmp_path):
    assert (
        main(["view", "--set", "hinges.absorber.law=none", "--save", str(tmp_path / "v.rrd")]) == 0
    )
    r = RrdReader(str(tmp_path / "v.rrd"))
    texts = []
    for ch in r.store().stream():
        if ch.entity_path == "/events" and not ch.is_static:
            texts += [str(x) for x in ch.to_record_batch().column("TextLog:text").to_pylist()]
    assert any("limit violated" in t and "hinge moment" in t for t in texts)


def test_grid_maps_and_trajectories(tmp_path):
    store = tmp_path / "grid"
    assert (
        main(
            [
                "grid",
                "--F",
                "0.6,0.7",
                "--t-sr",
                "0.9,1.0",
                "--workers",
                "1",
                "--no-report",
                "--out",
                str(store),
            ]
        )
        == 0
    )
    assert main(["view", "--grid", str(store), "--save", str(tmp_path / "g.rrd")]) == 0
    ents, _ = read_rrd(tmp_path / "g.rrd")
    for name in ("n_min_total", "V_contributing", "E_contributing"):
        assert ents[f"/grid/{name}"][1] == 1
    traj = [e for e in ents if e.startswith("/grid/trajectories/")]
    assert len(traj) == 4 * 2
    assert "/grid/trajectories/F_0.700/T_SR_1.000/theta_B" in ents


def _static_columns(path, entity):
    """The columns of an entity's static chunk: {column name: list of values}."""
    for ch in RrdReader(str(path)).store().stream():
        if ch.entity_path == entity and ch.is_static:
            batch = ch.to_record_batch()
            return {n: batch.column(n).to_pylist() for n in batch.schema.names}
    raise KeyError(entity)


def test_grid_failure_cause_and_lock_slack_layers(tmp_path):
    """The grid view's failure-cause and lock-slack maps are the store's nominal runs."""
    import sqlite3

    store = tmp_path / "grid"
    grid = ["grid", "--F", "0.15,0.7", "--t-sr", "0,1.0,2.0", "--workers", "1", "--no-report"]
    assert main([*grid, "--out", str(store)]) == 0
    rrd = tmp_path / "g.rrd"
    assert main(["view", "--grid", str(store), "--no-trajectories", "--save", str(rrd)]) == 0
    ents, _ = read_rrd(rrd)
    for name in ("nominal_status", "failure_cause", "lock_slack"):
        assert ents[f"/grid/{name}"][1] == 1
    db = sqlite3.connect(store / "results.sqlite")
    nominal = db.execute(
        "SELECT F, T_SR, status, failure_cause, lock_slack_s FROM runs "
        "WHERE dispersion = 'nominal' ORDER BY F, T_SR"
    ).fetchall()
    db.close()
    assert {c for *_, c, _ in nominal} >= {"still moving at the end", "tips in contact", None}

    def labels(entity):
        cols = _static_columns(rrd, entity)
        (name,) = [n for n in cols if n.endswith(":labels")]
        return [str(x) for x in cols[name][0]]

    assert labels("/grid/failure_cause") == [c or "no failure" for *_, c, _ in nominal]
    assert labels("/grid/nominal_status") == [st for _, _, st, _, _ in nominal]
    assert labels("/grid/lock_slack") == [
        "a wing never locked" if v is None else f"{v:.3f} s" for *_, v in nominal
    ]


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        ([], "needs one of --save"),
        (["--save", "/nonexistent/dir/x.rrd"], "--save"),
        (["--mcap", "/nonexistent.mcap", "--save", "x.rrd"], "no such file"),
        (["--run", "/nonexistent", "--save", "x.rrd"], "--run"),
    ],
)
def test_view_bad_input(args, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["view", *args]) == 2
    assert needle in capsys.readouterr().err


def test_connect_streams_to_a_running_server(tmp_path, capsys):
    """--connect against a local Rerun gRPC server (127.0.0.1)."""
    import socket
    import subprocess
    import sys
    import time

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    code = (
        "import rerun as rr, time; rr.init('srv', spawn=False); "
        f"print(rr.serve_grpc(grpc_port={port}), flush=True); time.sleep(60)"
    )
    srv = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        url = srv.stdout.readline().strip()
        assert url.startswith("rerun+http://127.0.0.1:")
        time.sleep(0.5)
        assert main(["view", "--connect", url]) == 0
        assert "sent deployment" in capsys.readouterr().out
    finally:
        srv.kill()
        srv.wait(30)


def test_limit_lines_are_labelled_from_the_configuration(tmp_path):
    """The limit lines carry the configured values, not the paper's numbers."""
    path = tmp_path / "limits.rrd"
    args = [
        "view",
        "--save",
        str(path),
        "--set",
        "limits.hinge_moment_max_Nm=12.5",
        "--set",
        "limits.load_factor_max=4",
    ]
    assert main(args) == 0
    ents, _ = read_rrd(path)
    assert "/plots/hinge_moment/limit_max_12_5_n_m" in ents
    assert "/plots/load_factor/limit_max_4" in ents
    assert "/plots/hinge_moment/limit_max_18_n_m" not in ents
    assert {"/plots/bending/limit_min__16_n_m", "/plots/bending/limit_max_26_n_m"} <= set(ents)


# ---- endings: exit codes, nothing left behind ---------------------------------------------------
def _listing(d):
    return sorted(p.name for p in d.iterdir())


def test_save_leaves_nothing_when_logging_fails(tmp_path, monkeypatch, capsys):
    """An exception while logging: no temporary file, and an existing FILE is left as it was."""
    from marsdeploy_tools import viewer

    out = tmp_path / "out.rrd"
    out.write_bytes(b"an older recording")

    def planted(*a, **k):
        raise RuntimeError("planted failure")

    monkeypatch.setattr(viewer, "log_deployment", planted)
    assert main(["view", "--save", str(out)]) == 1
    assert "planted failure" in capsys.readouterr().err
    assert _listing(tmp_path) == ["out.rrd"]
    assert out.read_bytes() == b"an older recording"


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_save_interrupted_leaves_nothing(tmp_path, sig):
    """Ctrl-C or SIGTERM while the file is being written: exit 130, no temporary file."""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "out.rrd"
    argv = [sys.executable, "-m", "sim_core.cli", "view", "--save", str(out)]
    # 3001 samples: about a second of logging to interrupt
    p = subprocess.Popen([*argv, "--set", "output.dt_s=0.001"], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    while not any(n.startswith(".") for n in _listing(tmp_path)):
        assert p.poll() is None and time.monotonic() < deadline, "no temporary file was seen"
        time.sleep(0.01)
    p.send_signal(getattr(signal, sig))
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert "interrupted" in err
    assert _listing(tmp_path) == []


@pytest.mark.parametrize("where", ["dir", "proc", "sys"])
def test_save_where_no_file_can_be_written(tmp_path, capsys, where):
    target = {"dir": tmp_path / "a.rrd", "proc": "/proc/x.rrd", "sys": "/sys/x.rrd"}[where]
    if where == "dir":
        target.mkdir()
    assert main(["view", "--save", str(target)]) == 2
    err = capsys.readouterr().err
    assert "--save" in err and "Traceback" not in err
    assert _listing(tmp_path) == (["a.rrd"] if where == "dir" else [])
    if where == "dir":
        assert _listing(target) == []


@pytest.mark.parametrize("source", ["dir", "/proc", "/sys", "/proc/self/status"])
def test_mcap_that_is_not_a_recording_file(tmp_path, capsys, source):
    path = tmp_path if source == "dir" else source
    assert main(["view", "--mcap", str(path), "--save", str(tmp_path / "x.rrd")]) == 2
    err = capsys.readouterr().err
    assert "--mcap" in err and "Traceback" not in err
    assert not (tmp_path / "x.rrd").exists()


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    path = tmp_path_factory.mktemp("recorded") / "run.mcap"
    assert main(["simulate", "--mcap", str(path)]) == 0
    return path


def test_mcap_of_a_damaged_or_unfinished_recording_exits_4(recorded, tmp_path, capsys):
    """One rule with the mcap commands: viewed from what the file holds, what it lacks said,
    exit 4."""
    from recording_copies import cut_copy, unfinished_copy

    cut, killed = tmp_path / "cut.mcap", tmp_path / "killed.mcap"
    cut_copy(recorded, cut)
    unfinished_copy(recorded, killed)
    for path, needle in ((cut, "is damaged"), (killed, "the run did not finish")):
        rrd = tmp_path / f"{path.stem}.rrd"
        assert main(["view", "--mcap", str(path), "--save", str(rrd)]) == 4
        err = capsys.readouterr().err
        assert needle in err and "exit 4" in err
        ents, _ = read_rrd(rrd)
        assert 0 < ents["/world/B"][0] < 601  # what the file holds


def test_connect_to_a_dead_port_fails(capsys):
    """Nothing listens there: exit 1 saying so, never "sent" (the Rerun SDK's flush fails)."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # free once closed
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    assert main(["view", "--connect", url]) == 1
    out = capsys.readouterr()
    assert f"nothing listens at {url}" in out.err
    assert "sent" not in out.out


@pytest.mark.parametrize("addr", ["bogus", "http://127.0.0.1:9876/proxy", "rerun+http://:1/proxy"])
def test_connect_to_something_that_is_not_an_address(addr, capsys):
    import time

    t0 = time.monotonic()
    assert main(["view", "--connect", addr]) == 2
    err = capsys.readouterr().err
    assert "--connect" in err and "Traceback" not in err
    assert time.monotonic() - t0 < 5.0  # refused before any simulation
