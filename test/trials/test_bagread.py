"""BagWriter + bagread without ROS: round trips, splits, crash tolerance, a second reader, bad input."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability, QosReliability

from bagfixtures import labelled, odometry
from crawler_sm_adrc.trials.bagread import BagError, iter_connections, read_bag
from crawler_sm_adrc.trials.bagwrite import BagWriter, qos

ODOM, ARR = "nav_msgs/msg/Odometry", "std_msgs/msg/Float64MultiArray"


def _fill(w: BagWriter, n: int, t0: float = 10.0, dt: float = 0.01):
    """n odometry + n arrays; returns what was written: {topic: [(t_ns, x)]}."""
    co = w.add_topic("/odom", ODOM, [qos("best_effort")])
    ca = w.add_topic("/controller/disturbance", ARR, [qos()])
    sent = {"/odom": [], "/controller/disturbance": []}
    for k in range(n):
        t = t0 + k * dt
        ns = int(round(t * 1e9))
        w.write(co, ns, odometry(t, 0.1 * k, -0.2 * k, 0.01 * k))
        w.write(ca, ns + 1000, labelled(("linear", "angular"), (k, -k)))
        sent["/odom"].append((ns, 0.1 * k))
        sent["/controller/disturbance"].append((ns + 1000, float(k)))
    return sent


def _got(bag):
    return {"/odom": [(t, m.pose.pose.position.x) for t, m in bag.messages["/odom"]],
            "/controller/disturbance": [(t, float(m.data[0])) for t, m in bag.messages["/controller/disturbance"]]}


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_round_trip_counts_contents_qos_metadata(tmp_path, storage):
    with BagWriter(tmp_path / "b", storage) as w:
        sent = _fill(w, 300)
    bag = read_bag(tmp_path / "b")
    assert bag.notes == [] and bag.storage == storage
    got = _got(bag)
    for topic in sent:
        assert [t for t, _ in got[topic]] == [t for t, _ in sent[topic]]
        np.testing.assert_allclose([v for _, v in got[topic]], [v for _, v in sent[topic]], rtol=0, atol=1e-12)
    # metadata.yaml as rosbags' own reader (the format ros2 bag info reads) sees it
    with AnyReader([tmp_path / "b"]) as r:
        assert r.message_count == 600
        assert {c.topic: c.msgcount for c in r.connections} == {t: 300 for t in sent}
        assert r.duration == sent["/controller/disturbance"][-1][0] - sent["/odom"][0][0] + 1
    qos_of = {c.topic: c.ext.offered_qos_profiles[0] for c in iter_connections(tmp_path / "b")}
    assert qos_of["/odom"].reliability == QosReliability.BEST_EFFORT
    assert qos_of["/controller/disturbance"].durability == QosDurability.VOLATILE
    assert bag.listed_counts == {t: 300 for t in sent}


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_split_by_duration_and_size(tmp_path, storage):
    with BagWriter(tmp_path / "d", storage, split_duration=1.0) as w:
        sent = _fill(w, 350)                       # 3.5 s -> 4 files
    bag = read_bag(tmp_path / "d")
    assert [f.name for f in bag.files] == [f"d_{k}{'.mcap' if storage == 'mcap' else '.db3'}" for k in range(4)]
    assert _got(bag)["/odom"] == [(t, pytest.approx(v)) for t, v in sent["/odom"]]
    with AnyReader([tmp_path / "d"]) as r:         # metadata lists every file
        assert r.message_count == 700
    if storage == "mcap":
        with BagWriter(tmp_path / "s", storage, split_size=40_000, flush_period=1e-3) as w:
            _fill(w, 400)
        files = sorted((tmp_path / "s").glob("*.mcap"))
        assert len(files) >= 3
        assert all(f.stat().st_size < 60_000 for f in files)
        assert read_bag(tmp_path / "s").count("/odom") == 400


class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_unclosed_bag_opens_with_both_readers(tmp_path, storage):
    """What kill -9 leaves: everything up to the last flush, readable as it is."""
    clock = _Clock()
    w = BagWriter(tmp_path / "k", storage, clock=clock, flush_period=0.5, metadata_period=1.0)
    co = w.add_topic("/odom", ODOM, [qos()])
    for k in range(200):                            # 100 Hz for 2 s of the writer's clock
        clock.t = k * 0.01
        w.write(co, k * 10_000_000, odometry(k * 0.01, k, 0.0, 0.0))
    shutil.copytree(tmp_path / "k", tmp_path / "copy")   # the disk at this instant
    w.close()
    bag = read_bag(tmp_path / "copy")
    n = bag.count("/odom")
    assert 150 <= n < 200                           # lost: only what came after the last flush
    assert [m.pose.pose.position.x for _, m in bag.messages["/odom"]] == list(range(n))
    with AnyReader([tmp_path / "copy"]) as r:        # rosbags' reader, metadata at most 1 s old
        assert sum(1 for _ in r.messages()) == n
        assert r.connections[0].msgcount >= 100
    if storage == "mcap":
        from mcap.reader import make_reader
        with open(next((tmp_path / "copy").glob("*.mcap")), "rb") as f:
            assert sum(1 for _ in make_reader(f).iter_messages()) == n


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.floats(0.0, 1.0))
def test_truncated_mcap_reads_a_prefix(tmp_path_factory, cut):
    """A file cut anywhere (disk full, kill mid-flush) reads as a prefix of what was written."""
    d = tmp_path_factory.mktemp("t")
    with BagWriter(d / "b", flush_period=1e-9) as w:   # one chunk per message
        co = w.add_topic("/odom", ODOM, [qos()])
        for k in range(40):
            w.write(co, k, odometry(k, k, 0.0, 0.0))
    f = d / "b" / "b_0.mcap"
    data = f.read_bytes()
    f.write_bytes(data[:int(cut * len(data))])
    bag = read_bag(d / "b")
    xs = [m.pose.pose.position.x for _, m in bag.messages.get("/odom", [])]
    assert xs == list(range(len(xs)))
    if cut > 0.9:
        assert len(xs) >= 30


def test_second_independent_reader_agrees(tmp_path):
    """mcap + mcap_ros2 (their own CDR decoder) read the same values as rosbags/bagread."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with BagWriter(tmp_path / "b", split_duration=0.5) as w:
        _fill(w, 120)
    mine = read_bag(tmp_path / "b")
    theirs = {"/odom": [], "/controller/disturbance": []}
    for f in mine.files:
        with open(f, "rb") as fh:
            for _, ch, m, dec in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
                v = dec.pose.pose.position.x if ch.topic == "/odom" else dec.data[0]
                theirs[ch.topic].append((m.log_time, float(v)))
    assert theirs == _got(mine)


def test_duplicates_dropped_constant_values_kept(tmp_path):
    with BagWriter(tmp_path / "b") as w:
        co = w.add_topic("/odom", ODOM, [qos()])
        ca = w.add_topic("/track_cmd", ARR, [qos()])
        for k in range(10):
            w.write(co, k * 10, odometry(k, k, 0, 0))
            w.write(co, k * 10 + 3, odometry(k, k, 0, 0))          # same message again
            w.write(ca, k * 10, labelled(("left", "right"), (1.0, 1.0)))  # same value, new time
    bag = read_bag(tmp_path / "b")
    assert bag.count("/odom") == 10 and bag.duplicates == {"/odom": 10}
    assert bag.count("/track_cmd") == 10
    assert any("duplicate" in n for n in bag.notes)


def test_stale_or_missing_metadata_and_unlisted_files(tmp_path):
    clock = _Clock()
    w = BagWriter(tmp_path / "b", split_duration=1.0, clock=clock, metadata_period=100.0)
    co = w.add_topic("/odom", ODOM, [qos()])
    for k in range(250):
        clock.t = k * 0.01
        w.write(co, k * 10_000_000, odometry(k, k, 0, 0))
    w.flush()
    shutil.copytree(tmp_path / "b", tmp_path / "c")
    w.close()
    bag = read_bag(tmp_path / "c")      # metadata.yaml written at the splits, not since
    assert bag.count("/odom") == 250
    (tmp_path / "c" / "metadata.yaml").unlink()
    bag = read_bag(tmp_path / "c")
    assert bag.count("/odom") == 250 and any("no metadata.yaml" in n for n in bag.notes)


def test_bad_input(tmp_path):
    with pytest.raises(BagError, match="no such file"):
        read_bag(tmp_path / "nothing")
    (tmp_path / "plain").mkdir()
    (tmp_path / "plain" / "notes.txt").write_text("hello")
    with pytest.raises(BagError, match="not a rosbag2 bag"):
        read_bag(tmp_path / "plain")
    with pytest.raises(BagError, match="not a bag"):
        read_bag(tmp_path / "plain" / "notes.txt")
    (tmp_path / "fake").mkdir()
    (tmp_path / "fake" / "fake_0.mcap").write_bytes(b"this is no mcap file at all")
    with pytest.raises(BagError, match="bad magic"):
        read_bag(tmp_path / "fake")
    (tmp_path / "fake2").mkdir()
    (tmp_path / "fake2" / "x.db3").write_bytes(b"nor a database")
    with pytest.raises(BagError, match="sqlite3"):
        read_bag(tmp_path / "fake2")


def test_writer_refuses_bad_options(tmp_path):
    for kw, match in (({"storage": "bag1"}, "storage"), ({"split_duration": 0}, "split_duration"),
                      ({"flush_period": -1}, "flush_period"), ({"version": 5}, "version"),
                      ({"storage": "sqlite3", "compression": True}, "compression")):
        with pytest.raises(ValueError, match=match):
            BagWriter(tmp_path / "x", **kw)
    (tmp_path / "exists").mkdir()
    with pytest.raises(ValueError, match="exists"):
        BagWriter(tmp_path / "exists")
    with BagWriter(tmp_path / "ok") as w:
        w.add_topic("/odom", ODOM)
        with pytest.raises(ValueError, match="registered already"):
            w.add_topic("/odom", ODOM)
        with pytest.raises(ValueError, match="unknown to the typestore"):
            w.add_topic("/x", "my_msgs/msg/Nope")
    with pytest.raises(ValueError, match="reliability"):
        qos("sometimes")


def test_compressed_chunks_round_trip(tmp_path):
    with BagWriter(tmp_path / "z", compression=True) as w:
        sent = _fill(w, 100)
    assert _got(read_bag(tmp_path / "z"))["/odom"] == [(t, pytest.approx(v)) for t, v in sent["/odom"]]
