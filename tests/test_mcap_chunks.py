"""The chunked MCAP writer (sim_core.interface.mcap_chunks) writes the mcap library's file.

The same content (schemas and channels registered before and between messages, messages of
several channels in and out of log-time order, metadata in the middle, chunks closed at several
sizes, an empty file) through ``mcap.writer.Writer`` with its defaults and through
``ChunkedMcapWriter`` gives the same bytes, also when messages of one log time are added
together (``add_messages``); the library's reader reads it back, every index and the summary's
CRC checked.
"""

import io
import random

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from sim_core.interface.mcap_chunks import ChunkedMcapWriter


def script(seed: int, n: int) -> list[tuple]:
    """A writer's calls: ("schema", ...), ("channel", ...), ("message", ...), ("metadata", ...)."""
    rng = random.Random(seed)
    calls: list[tuple] = [("schema", "pkg/msg/A", "ros2msg", b"float64 x\n")]
    calls.append(("channel", "/a", "cdr", 1, {"offered_qos_profiles": "- depth: 0\n"}))
    channels, schemas, t = 1, 1, 1_000_000_000
    for k in range(n):
        r = rng.random()
        if r < 0.02:
            schemas += 1
            calls.append(("schema", f"pkg/msg/T{schemas}", "ros2msg", b"int32 v\n" * schemas))
        elif r < 0.05:
            channels += 1
            calls.append(("channel", f"/t{channels}", "cdr", rng.randint(1, schemas), {}))
        elif r < 0.055:
            calls.append(("metadata", f"m{k}", {"k": str(k)}))
        else:
            t += rng.randint(-2000, 50_000)  # now and then a message logged before the last
            data = rng.randbytes(rng.choice([0, 1, 5, 12, 300, 2000]))
            calls.append(("message", rng.randint(1, channels), t, data, t - 7, k))
    return calls


def replay(writer, calls) -> None:
    writer.start(profile="ros2", library="marsdeploy")
    for c in calls:
        if c[0] == "schema":
            writer.register_schema(name=c[1], encoding=c[2], data=c[3])
        elif c[0] == "channel":
            writer.register_channel(
                topic=c[1], message_encoding=c[2], schema_id=c[3], metadata=c[4]
            )
        elif c[0] == "metadata":
            writer.add_metadata(c[1], c[2])
        else:
            writer.add_message(
                channel_id=c[1], log_time=c[2], data=c[3], publish_time=c[4], sequence=c[5]
            )
    writer.finish()


@pytest.mark.parametrize(
    "seed,n,chunk_size",
    [(1, 0, 1024), (2, 1, 1024), (3, 400, 1024), (4, 3000, 65536), (5, 50, 10**7)],
)
def test_the_same_bytes_as_the_mcap_library(seed, n, chunk_size):
    calls = script(seed, n)
    theirs, mine = io.BytesIO(), io.BytesIO()
    replay(Writer(theirs, chunk_size=chunk_size), calls)
    replay(ChunkedMcapWriter(mine, chunk_size=chunk_size), calls)
    assert mine.getvalue() == theirs.getvalue()
    reader = make_reader(io.BytesIO(mine.getvalue()), validate_crcs=True)
    messages = [c for c in calls if c[0] == "message"]
    got = [(ch.id, m.log_time, m.data) for _, ch, m in reader.iter_messages(log_time_order=False)]
    assert got == [(c[1], c[2], c[3]) for c in messages]
    stats = reader.get_summary().statistics
    assert stats.message_count == len(messages)


def test_messages_added_together_give_the_same_bytes():
    """Runs of messages sharing a log time (publish time the same), one ``add_messages`` call
    each, against the library's ``add_message`` in turn; chunks closing inside a run."""
    rng = random.Random(7)
    runs = []
    t = 5_000_000
    for _ in range(300):
        t += rng.randint(0, 10_000)
        runs.append((t, [(rng.randint(1, 3), rng.randbytes(rng.choice([1, 7, 40, 900])))
                         for _ in range(rng.randint(0, 14))]))  # fmt: skip
    theirs, mine = io.BytesIO(), io.BytesIO()
    for out, batched in ((theirs, False), (mine, True)):
        w = Writer(out, chunk_size=4096) if not batched else ChunkedMcapWriter(out, 4096)
        w.start(profile="ros2", library="marsdeploy")
        for k in (1, 2):
            w.register_schema(name=f"pkg/msg/T{k}", encoding="ros2msg", data=b"int8 v\n")
        for c in (1, 2, 3):
            w.register_channel(topic=f"/c{c}", message_encoding="cdr", schema_id=1, metadata={})
        seq = {1: 0, 2: 0, 3: 0}
        for t, msgs in runs:
            rows = []
            for c, data in msgs:
                rows.append((c, seq[c], data))
                seq[c] += 1
            if batched:
                w.add_messages(rows, t)
            else:
                for c, q, data in rows:
                    w.add_message(channel_id=c, log_time=t, data=data, publish_time=t, sequence=q)
        w.finish()
    assert mine.getvalue() == theirs.getvalue()
