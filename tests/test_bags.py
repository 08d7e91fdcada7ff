"""Bags without ROS processes: compatibility with rosbags and mcap-ros2-support, rosbag2 v9
metadata, splitting, compression, crash recovery, damaged input, report and export."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from mcap_ros2.decoder import DecoderFactory
from rosbags.rosbag2 import Reader, ReaderError

from excavator_bags.export import export
from excavator_bags.format import BagError, qos
from excavator_bags.info import bag_info
from excavator_bags.playback import Selection, Timeline, due_messages, parse_remaps
from excavator_bags.reader import BagReader, RawMessage, log_time_ordered
from excavator_bags.recover import recover
from excavator_bags.report import FIGURES, write_report
from excavator_bags.writer import BagWriter
from excavator_batch.runner import BatchRun
from excavator_common import codec
from excavator_ros import player
from excavator_ros.bag_cli import main as bag_cli

JOINT_STATE = "sensor_msgs/msg/JointState"
MS = 1_000_000


def joint_state(t_ns: int, names: list[str], position: list[float], velocity: list[float], effort: list[float]) -> bytes:
    msg = codec.STORE.types[JOINT_STATE](header=codec.header(t_ns), name=names, position=np.array(position),
                                          velocity=np.array(velocity), effort=np.array(effort))
    return codec.serialize(msg, JOINT_STATE)


def joint(t_ns: int, value: float) -> bytes:
    return joint_state(t_ns, ["a", "b"], [value, -value], [0.0, 0.0], [1.0, 2.0])


def write_sample_bag(path, n=300, period_ns=10 * MS, **options):
    with BagWriter(path, **options) as bag:
        bag.add_topic("/best_effort", JOINT_STATE, [qos(reliable=False, depth=5)])
        for i in range(n):
            bag.write("/joints", JOINT_STATE, i * period_ns, joint(i * period_ns, i * 0.1))
            if i % 10 == 0:
                bag.write("/best_effort", JOINT_STATE, i * period_ns + 1, joint(i * period_ns + 1, -i))
    return path


def test_rosbags_and_mcap_ros2_read_every_message_identically(tmp_path):
    bag = write_sample_bag(tmp_path / "bag")
    written = [(m.topic, m.log_time_ns, m.data) for m in BagReader(bag).messages()]
    assert len(written) == 330
    with Reader(bag) as reader:
        via_rosbags = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
    assert sorted(via_rosbags) == sorted(written)
    decoded = []
    for file in sorted(bag.glob("*.mcap")):
        with file.open("rb") as stream:
            for _, channel, message, msg in make_reader(stream, decoder_factories=[DecoderFactory()]) \
                    .iter_decoded_messages():
                decoded.append((channel.topic, message.log_time, list(msg.position), list(msg.name)))
    assert len(decoded) == 330
    joints = [d for d in decoded if d[0] == "/joints"]
    assert joints[17] == ("/joints", 170 * MS, [pytest.approx(1.7), pytest.approx(-1.7)], ["a", "b"])


def test_metadata_is_rosbag2_version_9_with_counts_durations_and_qos(tmp_path):
    bag = write_sample_bag(tmp_path / "bag")
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["message_count"] == 330
    assert info["duration"]["nanoseconds"] == 299 * 10 * MS
    assert info["relative_file_paths"] == ["bag_0.mcap"] and info["files"][0]["message_count"] == 330
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert topics["/joints"]["message_count"] == 300 and topics["/best_effort"]["message_count"] == 30
    offered = topics["/best_effort"]["topic_metadata"]["offered_qos_profiles"][0]
    assert offered["reliability"] == "best_effort" and offered["depth"] == 5
    assert topics["/joints"]["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
    with Reader(bag) as reader:       # rosbags parses it back the same
        assert reader.message_count == 330 and reader.duration == 299 * 10 * MS + 1


@pytest.mark.parametrize("options, files", [({"max_file_duration_s": 1.0}, 3), ({"max_file_bytes": 20_000}, 0)])
def test_split_files_are_listed_and_read_as_one_bag(tmp_path, options, files):
    bag = write_sample_bag(tmp_path / "bag", **options)
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    names = info["relative_file_paths"]
    assert len(names) == files or (not files and len(names) > 2)
    assert names == [f"bag_{i}.mcap" for i in range(len(names))]
    assert sum(f["message_count"] for f in info["files"]) == 330
    with Reader(bag) as reader:
        assert sum(1 for _ in reader.messages()) == 330
    assert len(list(BagReader(bag).messages())) == 330


def test_zstd_compresses_chunks_that_every_reader_decodes(tmp_path):
    plain = write_sample_bag(tmp_path / "plain")
    packed = write_sample_bag(tmp_path / "packed", compression="zstd")
    with (packed / "packed_0.mcap").open("rb") as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    assert chunks and all(c.compression == "zstd" for c in chunks)
    assert (packed / "packed_0.mcap").stat().st_size < 0.5 * (plain / "plain_0.mcap").stat().st_size
    with Reader(packed) as reader:
        assert sum(1 for _ in reader.messages()) == 330


@settings(max_examples=60, deadline=None)
@given(messages=st.lists(st.tuples(st.integers(0, 2), st.integers(0, 30)), max_size=120),
       chunk_size=st.integers(40, 600), compressed=st.booleans(),
       topics=st.sampled_from([None, {"/a"}, {"/b", "/c"}, {"/none"}]))
def test_log_time_order_is_mcaps_own(tmp_path_factory, messages, chunk_size, compressed, topics):
    """Overlapping chunks, equal log times, a topic filter: the reader's heap yields the very order
    of mcap's iter_messages(log_time_order=True)."""
    file = tmp_path_factory.mktemp("order") / "order.mcap"
    with file.open("wb") as stream:
        writer = Writer(stream, chunk_size=chunk_size,
                        compression=CompressionType.ZSTD if compressed else CompressionType.NONE)
        writer.start()
        schema = writer.register_schema("s", "ros2msg", b"")
        channels = [writer.register_channel(topic, "cdr", schema) for topic in ("/a", "/b", "/c")]
        for i, (channel, t) in enumerate(messages):
            writer.add_message(channels[channel], log_time=t, data=i.to_bytes(4, "little"), publish_time=t)
        writer.finish()
    with file.open("rb") as stream:
        reader = make_reader(stream)
        expected = [(c.topic, m.log_time, m.data) for _, c, m in
                    reader.iter_messages(topics=None if topics is None else list(topics), log_time_order=True)]
        ordered = [(c.topic, m.log_time, m.data) for c, m in log_time_ordered(stream, reader.get_summary(), topics)]
    assert ordered == expected
    assert len(ordered) == sum(1 for c, _ in messages if topics is None or ("/a", "/b", "/c")[c] in topics)


KILLED_WRITER = textwrap.dedent("""
    import os, signal, sys
    from pathlib import Path
    from excavator_bags.writer import BagWriter
    from excavator_common import codec
    from excavator_common.values import JointSample
    bag = BagWriter(Path(sys.argv[1]), max_file_duration_s=float(sys.argv[2]))
    bag.open()
    for i in range(1000):                 # 10 s of 100 Hz samples, flushed every 0.5 s of data
        t = i * 10_000_000
        bag.write("/joints", "sensor_msgs/msg/JointState", t,
                  codec.encode("/machine/wheel_states", JointSample(t, (i * 1.0, 0.0), (0.0, 0.0), ())))
        if i % 50 == 49:
            bag.flush()
    os.kill(os.getpid(), signal.SIGKILL)   # dies before closing: no summary, no metadata.yaml
""")


@pytest.mark.parametrize("split_s", [0.0, 3.0])
def test_recover_salvages_a_killed_writer_up_to_the_last_flush(tmp_path, split_s):
    bag = tmp_path / "bag"
    run = subprocess.run([sys.executable, "-c", KILLED_WRITER, str(bag), str(split_s)], capture_output=True)
    assert run.returncode == -9
    assert not (bag / "metadata.yaml").exists()
    with pytest.raises((FileNotFoundError, ReaderError)):
        Reader(bag).open()                 # unusable as it stands
    result = recover(bag)
    assert result.messages == 1000 and result.kept_originals.is_dir()
    with Reader(bag) as reader:            # readable again, with correct metadata
        stamps = [t for _, t, _ in reader.messages()]
        assert reader.message_count == 1000
    assert stamps == [i * 10_000_000 for i in range(1000)]


def test_recover_keeps_everything_flushed_when_the_last_chunk_is_cut(tmp_path):
    bag = tmp_path / "bag"
    subprocess.run([sys.executable, "-c", KILLED_WRITER.replace("bag.flush()", "bag.flush() if i < 900 else None"),
                    str(bag), "0"], capture_output=True)
    result = recover(bag)
    assert result.messages == 900          # the unflushed last 100 samples (1 s) are lost, nothing else


def _truncate(bag, fraction):
    file = next(bag.glob("*.mcap"))
    data = file.read_bytes()
    file.write_bytes(data[:int(len(data) * fraction)])


def test_truncated_mcap_yields_what_precedes_the_damage(tmp_path, capsys):
    with BagWriter(tmp_path / "flushed") as writer:           # many chunks
        for i in range(3000):
            writer.write("/joints", JOINT_STATE, i * MS, joint(i * MS, 1.0))
            if i % 100 == 99:
                writer.flush()
    _truncate(tmp_path / "flushed", 0.6)
    reader = BagReader(tmp_path / "flushed")
    got = list(reader.messages())
    assert 1000 < len(got) < 2000 and reader.problems and "truncated" in reader.problems[0]
    assert bag_cli(["info", str(tmp_path / "flushed")]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "Traceback" not in err
    assert recover(tmp_path / "flushed").messages == len(got)


def test_missing_or_corrupt_metadata_falls_back_to_the_files(tmp_path, capsys):
    bag = write_sample_bag(tmp_path / "bag")
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed")
    reader = BagReader(bag)
    assert len(list(reader.messages())) == 330 and "corrupt" in reader.problems[0]
    info = bag_info(reader)
    assert info.message_count == 330 and not info.from_metadata
    assert {t.name: t.count for t in info.topics} == {"/joints": 300, "/best_effort": 30}
    (bag / "metadata.yaml").unlink()
    assert bag_cli(["info", str(bag)]) == 0
    assert "metadata.yaml is missing" in capsys.readouterr().err
    recover(bag)
    untouched = recover(bag)                               # a complete bag is left alone
    assert untouched.kept_originals is None and "nothing was changed" in untouched.problems[0]
    assert BagReader(bag).problems == [] and bag_info(BagReader(bag)).message_count == 330


def test_unknown_message_type_is_reported_and_the_rest_is_read(tmp_path):
    from mcap_ros2.writer import Writer as McapRos2Writer
    path = tmp_path / "foreign.mcap"
    with path.open("wb") as stream:
        writer = McapRos2Writer(stream)
        custom = writer.register_msgdef("acme_msgs/msg/Gadget", "float64 speed\nstring label")
        point = writer.register_msgdef("geometry_msgs/msg/Point", "float64 x\nfloat64 y\nfloat64 z")
        for i in range(10):
            writer.write_message("/gadget", custom, {"speed": i * 1.5, "label": f"g{i}"}, log_time=i * MS)
            writer.write_message("/point", point, {"x": float(i), "y": 0.0, "z": 0.0}, log_time=i * MS + 1)
        writer.finish()
    reader = BagReader(path)
    decoded = list(reader.decoded())
    points = [m for topic, _, m in decoded if topic == "/point"]
    gadgets = [m for topic, _, m in decoded if topic == "/gadget"]
    assert [p.x for p in points] == [float(i) for i in range(10)]
    assert [g.label for g in gadgets] == [f"g{i}" for i in range(10)]   # registered from the bag's schema


def test_garbage_and_empty_bags_give_clear_errors(tmp_path, capsys):
    garbage = tmp_path / "garbage"
    garbage.mkdir()
    (garbage / "garbage_0.mcap").write_bytes(b"not an mcap file at all")
    assert bag_cli(["report", str(garbage)]) == 2
    assert "no readable messages" in capsys.readouterr().err
    with BagWriter(tmp_path / "empty"):
        pass
    assert bag_cli(["info", str(tmp_path / "empty")]) == 0
    assert "Messages:          0" in capsys.readouterr().out
    assert bag_cli(["report", str(tmp_path / "empty")]) == 2
    assert bag_cli(["info", str(tmp_path / "nowhere")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_export_csv_and_parquet_hold_the_messages(tmp_path):
    bag = write_sample_bag(tmp_path / "bag")
    written, problems = export(bag, tmp_path / "csv", "csv")
    assert problems == [] and set(written) == {"/joints", "/best_effort"}
    rows = list(csv.DictReader(written["/joints"].open()))
    assert len(rows) == 300
    assert float(rows[42]["position.0"]) == pytest.approx(4.2) and rows[42]["name.1"] == "b"
    assert int(rows[42]["log_time_ns"]) == 420 * MS and int(rows[42]["header.stamp.nanosec"]) == 420 * MS
    import pyarrow.parquet as pq
    written, _ = export(bag, tmp_path / "pq", "parquet", {"/joints"})
    table = pq.read_table(written["/joints"])
    assert table.num_rows == 300 and table.column("position.1").to_pylist()[10] == pytest.approx(-1.0)
    # A topic the bag does not have is refused, naming what it does have, and nothing is written.
    with pytest.raises(BagError, match=r"no messages on /nope in .*topics with messages: /best_effort, /joints"):
        export(bag, tmp_path / "typo", "csv", {"/joints", "/nope"})
    assert not (tmp_path / "typo").exists()


def test_timeline_selection_and_remaps():
    line = Timeline(start_ns=1_000 * MS, rate=2.0, duration_ns=500 * MS)
    assert line.due_s(1_000 * MS) == 0.0 and line.due_s(1_400 * MS) == pytest.approx(0.2)
    assert line.due_s(999 * MS) is None and line.due_s(1_501 * MS) is None
    assert line.bag_time_ns(0.1) == 1_200 * MS
    messages = [RawMessage("/x", "t", t * MS, b"") for t in range(0, 3000, 100)]
    due = [round(d, 3) for d, _ in due_messages(messages, line)]
    assert due == [0.0, 0.05, 0.1, 0.15, 0.2, 0.25]
    with pytest.raises(BagError, match="rate"):
        Timeline(0, rate=0.0)
    pick = Selection(frozenset({"/a"}), regex="^/machine/", exclude="status")
    assert [pick.wants(t) for t in ("/a", "/machine/odom", "/machine/base_status", "/b")] == [True, True, False, False]
    assert Selection().wants("/anything")
    assert parse_remaps(["/a:=/b"]) == {"/a": "/b"}
    with pytest.raises(BagError, match="remap"):
        parse_remaps(["/a=/b"])
    with pytest.raises(BagError, match="regex"):
        Selection(regex="(")


def test_report_has_every_figure_and_agrees_with_the_emulator(tmp_path, stack_config):
    bag = tmp_path / "run"
    BatchRun(stack_config, waypoints=[(2.0, 0.0), (3.0, 1.0)], bag_path=bag).run()
    metrics = write_report([bag], tmp_path / "report")
    for name in ("trajectory", "wheel_torques", "tracking_error", "network"):
        assert (tmp_path / "report" / f"{name}.png").stat().st_size > 10_000
    assert set(metrics["figures"]) == {"trajectory", "wheel_torques", "tracking_error", "network"} <= set(FIGURES)
    for name, link in metrics["links"].items():
        emulator = metrics["emulator"][name]
        # every packet the emulator dropped is missing on the far side; none other is
        assert link["lost"] + link["before_first_delivery"] == int(emulator["dropped"]) + int(emulator["in_flight"])
    report = (tmp_path / "report" / "report.md").read_text()
    assert "emulator" in report and "![" in report
    assert "position tracking error: mean" in report
    assert json.loads((tmp_path / "report" / "metrics.json").read_text())["position_error_m"]["samples"] > 100
    html = (tmp_path / "report" / "report.html").read_text()
    assert html.count("<img") == len(metrics["figures"])
    compared = write_report([bag, bag], tmp_path / "compare")
    assert len(compared["runs"]) == 2
    dig = tmp_path / "dig"                 # the arm's figures appear when the arm moved
    BatchRun(stack_config, arm_goal="dig", bag_path=dig, max_duration_s=8.0).run()
    assert {"arm_errors", "arm_torques"} <= set(write_report([dig], tmp_path / "dig-report")["figures"])
    dig_report = (tmp_path / "dig-report" / "report.md").read_text()
    assert "position tracking error: none (no base reference" in dig_report and "nan" not in dig_report


def test_player_cli_refuses_bad_options(tmp_path, capsys):
    bag = write_sample_bag(tmp_path / "bag")
    assert bag_cli(["play", str(bag), "--remap", "nonsense"]) == 2
    assert "bad remap" in capsys.readouterr().err
    assert bag_cli(["play", str(bag), "--regex", "("]) == 2


def test_player_refuses_an_unknown_realtime_mode_before_it_joins_the_graph(tmp_path, capsys, monkeypatch):
    bag = write_sample_bag(tmp_path / "bag")
    started: list[object] = []
    monkeypatch.setattr(player.rclpy, "init", lambda **kwargs: started.append(kwargs))
    monkeypatch.setenv("EXCAVATOR_REALTIME", "always")
    assert bag_cli(["play", str(bag)]) == 2
    assert "EXCAVATOR_REALTIME must be one of ['on', 'off'], got 'always'" in capsys.readouterr().err
    assert started == []                   # refused before rclpy.init: no node was made
