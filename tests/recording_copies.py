"""Damaged and incomplete copies of a recording, for the tests of the commands that read one."""

import json
from pathlib import Path

from marsdeploy_tools.recording import read_recording

from sim_core.interface import contract as C
from sim_core.interface.mcap_writer import McapRos2Writer, qos_from_spec
from sim_core.interface.names import FINISHED


def unfinished_copy(src: Path, dst: Path, cut_s: float = 1.5) -> int:
    """The recording of a run whose simulator was killed at ``cut_s`` of sim time: nothing after
    it, no ``finished`` event and no verdict, the file closed properly (the recorder outlives the
    simulator). Returns the number of /truth/loads messages kept."""
    types = {t: (ty, q) for t, ty, q in C.RECORDED_TOPIC_SPECS}
    kept = 0
    with McapRos2Writer(dst) as w:
        for m in read_recording(src).messages:
            if m.log_ns > cut_s * 1e9 or m.topic == C.VERDICT:
                continue
            if m.topic == C.EVENTS and json.loads(m.msg.data)["kind"] == FINISHED:
                continue
            ty, q = types[m.topic]
            w.add_topic(m.topic, ty, [qos_from_spec(C.QOS_SPEC[q])])
            w.write(m.topic, m.data, m.log_ns, m.publish_ns)
            kept += m.topic == C.LOADS
    return kept


def cut_copy(src: Path, dst: Path, fraction: float = 0.6) -> None:
    """The first ``fraction`` of the file's bytes: a recorder killed while writing."""
    data = Path(src).read_bytes()
    Path(dst).write_bytes(data[: int(len(data) * fraction)])
