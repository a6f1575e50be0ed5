"""The dispatcher's MCAP log: rosbag2 layout, readable by standard readers, survives SIGKILL."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import yaml

from dispatcher.log.mcaplog import Decoder, LogError, LogWriter, MsgDefs, encoder, read_log


@pytest.fixture(scope="module")
def msgdefs() -> MsgDefs:
    return MsgDefs()


def write_sample(bag: Path, msgdefs: MsgDefs, n: int = 20,
                 crash_safe: bool = True) -> list[tuple[str, str, dict]]:
    """A log with an input topic of ours, a std type and a status topic; returns what went in."""
    written: list[tuple[str, str, dict]] = []
    enc_el = encoder("rulelang_msgs/msg/RegulatoryElement", msgdefs)
    enc_f = encoder("std_msgs/msg/Float64", msgdefs)
    enc_st = encoder("rulelang_msgs/msg/NetStatus", msgdefs)
    with LogWriter(bag, msgdefs, crash_safe=crash_safe) as log:
        for i in range(n):
            el = {"header": {"stamp": {"sec": i, "nanosec": 5}, "frame_id": "map"},
                  "kind": "stop", "id": i, "distance": 100.0 - i,
                  "position": {"x": 1.0 * i, "y": 2.0, "z": 0.0}, "junction": ""}
            st = {"stamp": {"sec": i, "nanosec": 0}, "event": "evolve", "instance": 3,
                  "net": "stop", "owner": "selector#1", "parent": 1,
                  "marking": ["stop.p.a", "stop.p.b"], "transition": "stop.t.go",
                  "cause": "message:next_element", "detail": "", "bundle_version": "v1"}
            for topic, type_, enc, msg in (
                    ("/map_manager/next_element", "rulelang_msgs/msg/RegulatoryElement", enc_el, el),
                    ("/local_nav/max_speed", "std_msgs/msg/Float64", enc_f, {"data": 0.5 * i}),
                    ("/rulelang/status", "rulelang_msgs/msg/NetStatus", enc_st, st)):
                log.write(topic, type_, enc(msg), log_time_ns=(i + 1) * 1_000_000)
                written.append((topic, type_, msg))
    return written


def test_a_log_reads_back_every_record_with_its_topic_type_and_content(tmp_path, msgdefs):
    bag = tmp_path / "run1"
    written = write_sample(bag, msgdefs)
    log = read_log(bag)
    assert not log.truncated
    assert log.topics == {"/map_manager/next_element": "rulelang_msgs/msg/RegulatoryElement",
                          "/local_nav/max_speed": "std_msgs/msg/Float64",
                          "/rulelang/status": "rulelang_msgs/msg/NetStatus"}
    dec = Decoder(log.schemas)
    got = [(r.topic, r.type, dec.decode(r.type, r.data)) for r in log.records]
    assert got == written
    assert [r.sequence for r in log.records] == list(range(len(written)))


def test_the_log_is_in_rosbag2_layout_with_metadata(tmp_path, msgdefs):
    bag = tmp_path / "run2"
    write_sample(bag, msgdefs, n=4)
    assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml", "run2_0.mcap"]
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap"
    assert meta["message_count"] == 12
    assert {t["topic_metadata"]["name"]: t["message_count"]
            for t in meta["topics_with_message_count"]} == {
        "/map_manager/next_element": 4, "/local_nav/max_speed": 4, "/rulelang/status": 4}


def test_a_refreshed_metadata_file_is_what_yaml_writes_for_the_current_counts(tmp_path,
                                                                               msgdefs):
    """The refresh fills the numbers into a template dumped once per set of topics: the
    file is still exactly YAML's dump of `metadata()`, after records and after a new topic."""
    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
    enc_f = encoder("std_msgs/msg/Float64", msgdefs)
    log = LogWriter(tmp_path / "run", msgdefs)
    try:
        for i in range(30):
            if i == 17:
                log.add_topic("/late/topic", "std_msgs/msg/Float64", ("best_effort",
                                                                      "volatile", 5))
            topic = ("/a", "/b", "/late/topic")[i % 3] if i >= 17 else ("/a", "/b")[i % 2]
            log.write(topic, "std_msgs/msg/Float64", enc_f({"data": float(i)}),
                      log_time_ns=1_797_000_000_000_000_000 + i * 7_000_001)
            log.refresh_metadata()
            text = (tmp_path / "run" / "metadata.yaml").read_text()
            assert text == yaml.dump(log.metadata(), Dumper=dumper, sort_keys=False)
        meta = yaml.safe_load(text)["rosbag2_bagfile_information"]
        assert meta["message_count"] == 30 and meta["duration"]["nanoseconds"] == 29 * 7_000_001
    finally:
        log.close()


def test_the_standard_mcap_reader_with_the_ros2_decoder_opens_the_log(tmp_path, msgdefs):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    bag = tmp_path / "run3"
    write_sample(bag, msgdefs, n=3)
    with open(bag / "run3_0.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None
        assert {c.topic for c in summary.channels.values()} >= {"/rulelang/status"}
        decoded = [(ch.topic, msg) for _, ch, _, msg in reader.iter_decoded_messages()]
    statuses = [m for t, m in decoded if t == "/rulelang/status"]
    assert statuses[0].marking == ["stop.p.a", "stop.p.b"]


def test_the_rosbags_rosbag2_reader_opens_the_bag_folder(tmp_path, msgdefs):
    from rosbags.rosbag2 import Reader

    bag = tmp_path / "run4"
    write_sample(bag, msgdefs, n=5)
    with Reader(bag) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        count = sum(1 for _ in reader.messages())
    assert topics["/local_nav/max_speed"] == "std_msgs/msg/Float64"
    assert count == 15


def test_a_file_cut_anywhere_reads_up_to_the_cut_without_error(tmp_path, msgdefs):
    bag = tmp_path / "full"
    write_sample(bag, msgdefs, n=10)
    data = (bag / "full_0.mcap").read_bytes()
    full = read_log(bag).records
    # Every cut position in the first records, then a spread over the rest of the file.
    cuts = list(range(400)) + list(range(400, len(data), 37))
    for cut in cuts:
        cut_file = tmp_path / "cut.mcap"
        cut_file.write_bytes(data[:cut])
        log = read_log(cut_file)
        assert log.truncated
        assert log.records == full[: len(log.records)]  # a prefix, never garbage


def test_a_folder_holding_a_log_is_not_overwritten(tmp_path, msgdefs):
    bag = tmp_path / "used"
    write_sample(bag, msgdefs, n=1)
    before = (bag / "used_0.mcap").read_bytes()
    with pytest.raises(LogError, match="already holds files"):
        LogWriter(bag, msgdefs)
    assert (bag / "used_0.mcap").read_bytes() == before


def test_an_unknown_message_type_is_a_clear_error(tmp_path, msgdefs):
    with LogWriter(tmp_path / "x", msgdefs) as log, pytest.raises(
            LogError, match="no_such_pkg/msg/Thing"):
        log.write("/t", "no_such_pkg/msg/Thing", b"", 1)


def test_reading_a_missing_log_is_a_clear_error(tmp_path):
    with pytest.raises(LogError, match="no log at"):
        read_log(tmp_path / "nothing")


WRITER_CHILD = textwrap.dedent("""
    import sys, itertools
    from dispatcher.log.mcaplog import LogWriter, encoder
    enc = encoder("std_msgs/msg/Int64")
    log = LogWriter(sys.argv[1])
    for i in itertools.count():
        log.write("/counter", "std_msgs/msg/Int64", enc({"data": i}), log_time_ns=i + 1)
        print(i, flush=True)  # acknowledged: the record was flushed before this line
""")


def test_a_writer_killed_with_sigkill_leaves_every_acknowledged_record_readable(tmp_path):
    bag = tmp_path / "killed"
    child = subprocess.Popen([sys.executable, "-c", WRITER_CHILD, str(bag)],
                             stdout=subprocess.PIPE, text=True, cwd=Path(__file__).parent.parent)
    assert child.stdout is not None
    acknowledged = -1
    deadline = time.monotonic() + 120
    try:
        while acknowledged < 3000 and time.monotonic() < deadline:
            line = child.stdout.readline()
            if not line:
                break
            acknowledged = int(line)
    finally:
        os.kill(child.pid, signal.SIGKILL)
        child.wait()
    assert acknowledged >= 3000, "the writer did not get going"
    log = read_log(bag)
    assert log.truncated  # no footer: the writer never finished
    dec = Decoder(log.schemas)
    values = [dec.decode(r.type, r.data)["data"] for r in log.records]
    assert len(values) >= acknowledged + 1
    assert values == list(range(len(values)))


def test_the_metadata_of_a_sigkilled_writer_is_made_current_from_its_mcap(tmp_path, msgdefs):
    import yaml

    from dispatcher.log.mcaplog import regenerate_metadata

    bag = tmp_path / "killed"
    child = subprocess.Popen([sys.executable, "-c", WRITER_CHILD, str(bag)],
                             stdout=subprocess.PIPE, text=True, cwd=Path(__file__).parent.parent)
    assert child.stdout is not None
    try:
        for line in child.stdout:
            if int(line) >= 500:  # 500 records acknowledged
                break
    finally:
        os.kill(child.pid, signal.SIGKILL)
        child.wait()

    def counted() -> int:
        info = yaml.safe_load((bag / "metadata.yaml").read_text())
        return int(info["rosbag2_bagfile_information"]["message_count"])

    records = read_log(bag).records
    assert counted() < len(records)  # stale: written when the topic was added
    meta = regenerate_metadata(bag)["rosbag2_bagfile_information"]
    assert counted() == meta["message_count"] == len(records)
    assert meta["duration"]["nanoseconds"] == records[-1].log_time_ns - records[0].log_time_ns
    # A closed log: the same metadata as its writer wrote.
    write_sample(tmp_path / "closed", msgdefs, n=30)
    written = yaml.safe_load((tmp_path / "closed" / "metadata.yaml").read_text())
    assert regenerate_metadata(tmp_path / "closed") == written


def _open_with_standard_readers(bag: Path) -> tuple[int, int]:
    """Messages mcap's indexed reader and rosbags' reader find in a bag folder."""
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader

    (mcap_file,) = bag.glob("*.mcap")
    with open(mcap_file, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        indexed = sum(1 for _ in reader.iter_messages())
    with Reader(bag) as rb:
        with_rosbags = sum(1 for _ in rb.messages())
    return indexed, with_rosbags


def test_a_log_cut_at_many_points_is_repaired_into_one_the_standard_readers_open(tmp_path,
                                                                                 msgdefs):
    """`rulelang log repair`: every record the cut left is in an indexed, summarised copy
    that mcap's indexed reader and rosbags open, with a metadata.yaml that counts them."""
    from dispatcher.log.mcaplog import repair

    bag = tmp_path / "full"
    write_sample(bag, msgdefs, n=30)
    data = (bag / "full_0.mcap").read_bytes()
    cuts = sorted({*range(0, len(data), max(1, len(data) // 40)), 9, 100, len(data) - 1})
    for i, cut in enumerate(cuts):
        cut_bag = tmp_path / f"cut{i}"
        cut_bag.mkdir()
        (cut_bag / f"cut{i}_0.mcap").write_bytes(data[:cut])
        readable = read_log(cut_bag).records
        fixed = tmp_path / f"fixed{i}"
        repair(cut_bag, fixed)
        assert _open_with_standard_readers(fixed) == (len(readable), len(readable)), cut
        if readable:
            from mcap.reader import make_reader

            with open(fixed / f"fixed{i}_0.mcap", "rb") as f:
                summary = make_reader(f).get_summary()
            assert summary is not None and summary.chunk_indexes, "not indexed"
        assert read_log(fixed).records == readable and not read_log(fixed).truncated
        meta = yaml.safe_load((fixed / "metadata.yaml").read_text())
        assert meta["rosbag2_bagfile_information"]["message_count"] == len(readable)


def test_the_log_repair_command_reports_what_it_kept(tmp_path, msgdefs):
    bag = tmp_path / "run"
    write_sample(bag, msgdefs, n=5)
    data = (bag / "run_0.mcap").read_bytes()
    (bag / "run_0.mcap").write_bytes(data[: len(data) // 2])
    out = subprocess.run([str(Path(sys.executable).parent / "rulelang"), "log", "repair",
                          str(bag), "-o", str(tmp_path / "ok")], capture_output=True,
                         text=True, check=False, timeout=120)
    assert out.returncode == 0 and "cut by a crash" in out.stdout, out.stderr
    again = subprocess.run([str(Path(sys.executable).parent / "rulelang"), "log", "repair",
                            str(bag), "-o", str(tmp_path / "ok")], capture_output=True,
                           text=True, check=False, timeout=120)
    assert again.returncode == 2 and "already holds files" in again.stderr


def test_a_simulations_log_is_written_indexed_as_it_goes_with_the_same_records(tmp_path,
                                                                             msgdefs):
    """`crash_safe=False` (a simulated run's log): chunked and indexed as it is written, no
    second pass at close; the same records, readable by the standard readers."""
    from mcap.reader import make_reader

    write_sample(tmp_path / "safe", msgdefs, n=30)
    write_sample(tmp_path / "fast", msgdefs, n=30, crash_safe=False)
    safe, fast = read_log(tmp_path / "safe"), read_log(tmp_path / "fast")

    def rows(log):
        return [(r.topic, r.type, r.log_time_ns, r.sequence, r.data) for r in log.records]

    assert rows(fast) == rows(safe) and len(rows(fast)) == 90 and not fast.truncated
    assert _open_with_standard_readers(tmp_path / "fast") == (90, 90)
    with open(tmp_path / "fast" / "fast_0.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.chunk_indexes
    counted = yaml.safe_load((tmp_path / "fast" / "metadata.yaml").read_text())
    assert counted["rosbag2_bagfile_information"]["message_count"] == 90


def _random_value(rng, spec, specs, depth=0):
    """A dict for a parsed message spec, with fields left out at random (the defaults)."""
    out = {}
    for f in spec.fields:
        # mcap_ros2 reads a field left out whose name is a dict method (LaneInfo's `clear`)
        # as that method, so true; the plan writes the default. Compared where both agree.
        if rng.random() < 0.2 and not hasattr(dict, f.name):
            continue
        t = f.type
        if not t.is_primitive_type():
            sub = specs[f"{t.pkg_name}/{t.type}"]
            out[f.name] = ([_random_value(rng, sub, specs, depth + 1)
                            for _ in range(rng.randint(0, 2))] if t.is_array
                           else _random_value(rng, sub, specs, depth + 1))
            continue

        def one(kind=t.type):
            if kind == "string":
                return rng.choice(["", "stop", "a longer string \u00e9", "x" * rng.randint(0, 9)])
            if kind == "bool":
                return rng.random() < 0.5
            if kind.startswith("float"):
                return rng.choice([0.0, -1.5, 3.25, 1e6, rng.randint(-5, 5)])
            return rng.randint(0, 100)
        out[f.name] = [one() for _ in range(rng.randint(0, 3))] if t.is_array else one()
    return out


def test_the_planned_encoder_writes_the_bytes_mcap_ros2_writes(msgdefs):
    """The log's encoder (a plan per type) against mcap_ros2's, on every type the logs carry,
    with random values and fields left out."""
    import random

    from mcap_ros2._dynamic import _for_each_msgdef, serialize_dynamic

    from dispatcher.log.protocol import TOPIC_TYPES

    types = set(TOPIC_TYPES.values()) | {
        "rulelang_msgs/msg/RegulatoryElement", "rulelang_msgs/msg/MergeReading",
        "rulelang_msgs/msg/TrafficLight", "rulelang_msgs/msg/PedestrianReading",
        "rulelang_msgs/msg/StopAt", "geometry_msgs/msg/PoseStamped", "std_msgs/msg/Float64",
        "std_msgs/msg/Empty", "std_msgs/msg/String", "rulelang_msgs/msg/LaneInfo"}
    rng = random.Random(7)
    for type_name in sorted(types):
        text = msgdefs.definition(type_name)
        specs: dict = {}

        def keep(name, short, spec, specs=specs):
            specs.update({name: spec, short: spec})

        _for_each_msgdef(type_name, text, keep)
        fast, slow = encoder(type_name, msgdefs), serialize_dynamic(type_name, text)[type_name]
        for _ in range(40):
            msg = _random_value(rng, specs[type_name], specs)
            assert fast(msg) == slow(msg), (type_name, msg)
