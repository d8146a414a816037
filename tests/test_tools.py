"""MCAP tools on offline recordings (``simulate --mcap``): info, evaluate, export, bad files."""

import csv
import json

import pytest
from conftest import require

require("mcap_ros2")
require("marsdeploy_tools")

from marsdeploy_tools.recording import read_recording, stamp_seconds  # noqa: E402
from mcap.writer import Writer  # noqa: E402
from recording_copies import unfinished_copy  # noqa: E402

from sim_core.cli import main  # noqa: E402
from sim_core.config import from_dict  # noqa: E402
from sim_core.evaluation import live_margins  # noqa: E402
from sim_core.interface import contract as C  # noqa: E402
from sim_core.interface.cdr import encoder  # noqa: E402
from sim_core.interface.mcap_writer import McapRos2Writer, qos_from_spec  # noqa: E402


@pytest.fixture(scope="module")
def offline(tmp_path_factory):
    d = tmp_path_factory.mktemp("offline")
    path = d / "run.mcap"
    assert main(["simulate", "--mcap", str(path), "--out", str(d / "out")]) == 0
    return path, d


def test_offline_recording_has_the_graphs_topics(offline):
    path, _ = offline
    rec = read_recording(path)
    assert rec.profile == "ros2" and not rec.partial
    types = {t: ty for t, ty, _ in C.TOPIC_SPECS}
    for name in [
        C.CLOCK,
        *C.ODOM.values(),
        C.HINGES,
        C.LOADS,
        C.EVENTS,
        C.VERDICT,
        *C.RELEASE_APPLIED.values(),
    ]:
        assert rec.topics[name].type == types[name]
    assert rec.topics[C.CLOCK].count == 601
    assert rec.event("started")["config"]["deployment"]["F"] == 0.7


def test_info_json(offline, capsys):
    path, _ = offline
    assert main(["mcap", "info", str(path), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["sim_time"] == [0.0, pytest.approx(3.0)]
    assert d["topics"][C.LOADS]["rate_hz"] == pytest.approx(200.0, rel=1e-6)
    assert d["parameters"]["F"] == 0.7 and d["parameters"]["T_SR_applied"] == 1.0
    summary = json.loads((offline[1] / "out" / "summary.json").read_text())
    assert d["verdict"]["status"] == summary["status"] == "success"  # the design point


def test_evaluate_matches_and_agrees_with_simulate(offline, capsys):
    path, d = offline
    assert main(["mcap", "evaluate", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["match"] is True
    summary = json.loads((d / "out" / "summary.json").read_text())
    for k, v in summary["margins"].items():  # 200 Hz samples against every integrator step
        assert out["margins"][k] == pytest.approx(v, abs=0.05)


def test_export_uses_simulates_columns(offline, tmp_path):
    path, d = offline
    assert main(["mcap", "export", str(path), "--out", str(tmp_path)]) == 0
    exported = list(csv.DictReader(open(tmp_path / "timeseries.csv")))
    reference = list(csv.DictReader(open(d / "out" / "timeseries.csv")))
    assert len(exported) == len(reference)
    for col in reference[0]:
        if col in ("thetadot_B", "thetadot_C"):
            continue
        assert col in exported[0], col
        for k in (0, 100, 300, 600):
            assert float(exported[k][col]) == pytest.approx(float(reference[k][col]), abs=1e-6), col
    assert (tmp_path / "topics" / "truth__loads.csv").exists()


def test_mismatch_is_reported(tmp_path, offline, capsys):
    """A recording whose verdict does not follow from its loads: exit 3."""
    src = read_recording(offline[0])
    bad = tmp_path / "tampered.mcap"
    with McapRos2Writer(bad) as w:
        types = {t: (ty, q) for t, ty, q in C.RECORDED_TOPIC_SPECS}
        for m in src.messages:
            ty, q = types[m.topic]
            w.add_topic(m.topic, ty, [qos_from_spec(C.QOS_SPEC[q])])
            data = m.data
            if m.topic == C.VERDICT:
                v = json.loads(m.msg.data)
                v["margins"]["hinge_moment"] += 1.0
                data = encoder("std_msgs/msg/String")({"data": json.dumps(v)})
            w.write(m.topic, data, m.log_ns, m.publish_ns)
    assert main(["mcap", "evaluate", str(bad)]) == 3
    assert "MISMATCH" in capsys.readouterr().out


def test_bad_files_are_clear_errors(tmp_path, offline, capsys):
    text = tmp_path / "notes.txt"
    text.write_text("not an mcap\n")
    assert main(["mcap", "info", str(text)]) == 2
    assert "not an MCAP file" in capsys.readouterr().err
    assert main(["mcap", "info", str(tmp_path / "missing.mcap")]) == 2
    assert "no such file" in capsys.readouterr().err
    other = tmp_path / "json.mcap"  # an MCAP file, but not ROS 2
    with open(other, "wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="test")
        sid = w.register_schema(name="x", encoding="jsonschema", data=b"{}")
        cid = w.register_channel(topic="/x", message_encoding="json", schema_id=sid)
        w.add_message(cid, log_time=0, data=b"{}", publish_time=0)
        w.finish()
    assert main(["mcap", "info", str(other)]) == 2
    assert "not a ROS 2 recording" in capsys.readouterr().err
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    assert main(["mcap", "info", str(empty)]) == 2


def test_simulate_mcap_bad_directory(tmp_path, capsys):
    assert main(["simulate", "--mcap", str(tmp_path / "no" / "x.mcap")]) == 2
    assert "--mcap" in capsys.readouterr().err


def _chunks(path):
    """(start offset, length, message count) of every chunk, from the intact file's summary;
    the counts from the MessageIndex records (opcode, length, channel id u16, records length u32,
    then 16 bytes per message)."""
    import struct

    from mcap.reader import make_reader

    data = path.read_bytes()
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    out = []
    for ci in summary.chunk_indexes:
        n = 0
        for offset in ci.message_index_offsets.values():
            (records_len,) = struct.unpack_from("<I", data, offset + 1 + 8 + 2)
            n += records_len // 16
        out.append((ci.chunk_start_offset, ci.chunk_length, n))
    return out, summary.statistics.message_count


def _expect_damage(path, capsys, tmp_path):
    """info, evaluate and export each say the file is damaged and exit 4 (never 0)."""
    assert main(["mcap", "info", str(path), "--json"]) == 4
    captured = capsys.readouterr()
    assert "is damaged" in captured.err and "Traceback" not in captured.err
    d = json.loads(captured.out)
    assert d["damaged"] is True
    assert main(["mcap", "evaluate", str(path)]) == 4
    out = capsys.readouterr()
    assert "is damaged" in out.err and "DAMAGED recording" in out.out
    assert main(["mcap", "export", str(path), "--out", str(tmp_path / "export")]) == 4
    assert "is damaged" in capsys.readouterr().err
    return d


def test_flipped_bytes_in_a_chunk_drop_that_chunk_and_count_its_messages(offline, tmp_path, capsys):
    path, _ = offline
    chunks, total = _chunks(path)
    start, length, n_lost = chunks[len(chunks) // 2]
    data = bytearray(path.read_bytes())
    data[start + length // 2 : start + length // 2 + 16] = bytes(
        16
    )  # inside the compressed records
    bad = tmp_path / "flipped.mcap"
    bad.write_bytes(bytes(data))
    d = _expect_damage(bad, capsys, tmp_path)
    assert d["partial"] is False  # the rest of the file, summary included, is intact
    assert d["lost_messages"] == n_lost > 0
    assert d["messages"] == total - n_lost
    assert any(f"chunk {len(chunks) // 2 + 1} is damaged" in p for p in d["problems"])


def test_a_file_cut_inside_a_chunk_keeps_the_chunks_before(offline, tmp_path, capsys):
    path, _ = offline
    chunks, _ = _chunks(path)
    k = len(chunks) // 3
    start, length, _ = chunks[k]
    bad = tmp_path / "cut.mcap"
    bad.write_bytes(path.read_bytes()[: start + length // 2])
    d = _expect_damage(bad, capsys, tmp_path)
    assert d["partial"] is True
    assert d["lost_messages"] is None  # what the cut chunk held is not known
    assert d["messages"] == sum(n for _, _, n in chunks[:k])  # every complete chunk salvaged
    assert any("ends early" in p for p in d["problems"])


def test_a_file_without_its_summary_loses_no_message_but_says_so(offline, tmp_path, capsys):
    import struct

    path, _ = offline
    _, total = _chunks(path)
    data = path.read_bytes()
    # the file ends: Footer (summary_start u64, summary_offset_start u64, summary_crc u32), magic
    summary_start = struct.unpack_from("<Q", data, len(data) - 8 - 4 - 8 - 8)[0]
    assert 0 < summary_start < len(data)
    bad = tmp_path / "nosummary.mcap"
    bad.write_bytes(data[:summary_start])
    d = _expect_damage(bad, capsys, tmp_path)
    assert d["messages"] == total
    assert d["lost_messages"] == 0
    assert any("no summary section" in p for p in d["problems"])


def test_an_unfinished_run_gives_no_verdict_and_exit_4(offline, tmp_path, capsys):
    """A killed simulator (no 'finished' event): info and evaluate say the run did not finish,
    evaluate recomputes no status (only the margins so far) and both exit 4, as export does."""
    path = tmp_path / "killed.mcap"
    n = unfinished_copy(offline[0], path)
    assert main(["mcap", "info", str(path)]) == 4
    out = capsys.readouterr()
    assert "the run did not finish" in out.out and "the run did not finish" in out.err
    assert main(["mcap", "info", str(path), "--json"]) == 4
    d = json.loads(capsys.readouterr().out)
    assert d["finished"] is False and d["damaged"] is False and d["verdict"] is None
    assert main(["mcap", "evaluate", str(path)]) == 4
    out = capsys.readouterr()
    assert "the run did not finish" in out.out and "no verdict" in out.out
    assert "so far, not a verdict" in out.out
    for word in ("recomputed", "success", "danger", "failure", "matches"):
        assert word not in out.out
    assert main(["mcap", "evaluate", str(path), "--json"]) == 4
    e = json.loads(capsys.readouterr().out)
    assert e["finished"] is False and e["status"] is None and e["margins"] is None
    assert e["samples"] == n > 0 and e["t_last"] <= 1.5
    assert e["match"] is None
    rec = read_recording(path)  # the margins so far: what a live monitor shows at the cut
    loads = rec.of(C.LOADS)
    t = [stamp_seconds(m.msg.header) for m in loads]
    cols = {k: [m.msg.position[i] for m in loads] for i, k in enumerate(loads[0].msg.name)}
    cfg = from_dict(rec.event("started")["config"])
    expected = live_margins(t, cols, cfg.limits, cfg.evaluation.load_factor)
    assert e["margins_so_far"] == pytest.approx(expected)
    assert main(["mcap", "export", str(path), "--out", str(tmp_path / "x")]) == 4
    assert "the run did not finish" in capsys.readouterr().err


def test_a_directory_is_not_a_recording(tmp_path, capsys):
    assert main(["mcap", "info", str(tmp_path)]) == 2
    assert "is a directory, not a recording" in capsys.readouterr().err


@pytest.mark.parametrize("where", ["file", "proc", "sys"])
def test_export_out_is_checked_before_any_work(offline, tmp_path, capsys, where):
    """--out at an existing file, /proc or /sys: exit 2 naming --out, nothing written."""
    target = {
        "file": tmp_path / "taken.txt",
        "proc": "/proc/marsdeploy-export",
        "sys": "/sys/marsdeploy-export",
    }[where]
    if where == "file":
        target.write_text("keep me\n")
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["mcap", "export", str(offline[0]), "--out", str(target)]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == before
    if where == "file":
        assert target.read_text() == "keep me\n"


def test_stage_times_are_logged_and_reported_one_row_a_stage(tmp_path):
    """tools/stage.sh runs a command as a stage, keeps its exit code and logs its time; the
    report sums a stage's commands into one row, in the order the stages first ran, and marks a
    stage that failed."""
    import subprocess
    from pathlib import Path

    script = Path(__file__).parents[1] / "tools" / "stage.sh"
    env = {"PATH": "/usr/bin:/bin", "STAGE_LOG": str(tmp_path / "log")}

    def stage(*argv):
        return subprocess.run(["bash", str(script), *argv], env=env, capture_output=True, text=True)

    assert stage("install", "true").returncode == 0
    assert stage("lint", "sh", "-c", "exit 3").returncode == 3
    assert stage("install", "sh", "-c", "sleep 1").returncode == 0
    rows = (tmp_path / "log").read_text().split("\n")[:-1]
    assert [r.split()[0::2] for r in rows] == [["install", "0"], ["lint", "3"], ["install", "0"]]
    out = stage("--report").stdout.splitlines()
    assert out[1] == "stage times (wall):"
    names = [ln.split()[0] for ln in out[2:]]
    assert names == ["install", "lint", "total"]
    assert out[3].endswith("(exit 3)") and "(exit" not in out[2]
    assert int(out[2].split()[1]) >= 1  # both install commands, the second one slept a second
