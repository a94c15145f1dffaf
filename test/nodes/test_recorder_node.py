"""crawler_record over real DDS (loopback): what is published is what the bag holds; the
~/record service; kill -9 of a real recorder process; a SIL run recorded and reported."""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")  # before rclpy loads DDS
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)

import numpy as np  # noqa: E402
import yaml  # noqa: E402
import pytest  # noqa: E402
import rclpy  # noqa: E402
from geometry_msgs.msg import PoseStamped  # noqa: E402
from nav_msgs.msg import Odometry, Path as PathMsg  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from std_srvs.srv import SetBool  # noqa: E402

from crawler_sm_adrc.core import metrics  # noqa: E402
from crawler_sm_adrc.nodes import recorder_node  # noqa: E402
from crawler_sm_adrc.tools import record as record_cli  # noqa: E402
from crawler_sm_adrc.trials import analysis, recording  # noqa: E402
from crawler_sm_adrc.trials.bagread import iter_connections, read_bag  # noqa: E402
from machine_speed import guard  # noqa: E402

pytestmark = pytest.mark.ros
TOP = Path(recorder_node.__file__).resolve().parents[2]
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


@pytest.fixture
def graph():
    ctx = Context()
    rclpy.init(context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    node = Node("test_publisher", context=ctx)
    ex.add_node(node)
    yield ctx, ex, node
    ex.shutdown()
    node.destroy_node()
    ctx.try_shutdown()


def spin_until(ex, cond, timeout=10.0):
    end = time.monotonic() + guard(timeout)
    while not cond():
        if time.monotonic() > end:
            raise TimeoutError("condition not met")
        ex.spin_once(timeout_sec=0.01)


def _path_msg(n=20):
    m = PathMsg()
    m.header.frame_id = "map"
    for k in range(n):
        p = PoseStamped()
        p.pose.position.x = 0.1 * k
        m.poses.append(p)
    return m


def _odom(k):
    m = Odometry()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(k * 10_000_000, 10**9)
    m.header.frame_id = "map"
    m.pose.pose.position.x = 0.005 * k
    m.pose.pose.orientation.w = 1.0
    return m


def test_records_what_was_published_and_service_sessions(graph, tmp_path):
    ctx, ex, node = graph
    path_pub = node.create_publisher(PathMsg, "path", LATCHED)
    path_pub.publish(_path_msg())                       # before the recorder exists
    odom_pub = node.create_publisher(Odometry, "odom", qos_profile_sensor_data)  # best effort
    cmd_pub = node.create_publisher(Float64MultiArray, "track_cmd", 10)
    rec = recorder_node.BagRecorderNode(context=ctx, parameter_overrides=[
        Parameter("output", value=str(tmp_path / "b")), Parameter("graph_period", value=0.2)])
    ex.add_node(rec)
    try:
        spin_until(ex, lambda: odom_pub.get_subscription_count() and cmd_pub.get_subscription_count()
                   and rec.writer is not None and rec.writer.counts.get("/path"))
        for k in range(60):
            odom_pub.publish(_odom(k))
            cmd_pub.publish(Float64MultiArray(data=[k, -k]))
            ex.spin_once(timeout_sec=0.002)
        spin_until(ex, lambda: rec.writer.counts.get("/odom", 0) >= 60 and rec.writer.counts.get("/track_cmd", 0) >= 60)
        client = node.create_client(SetBool, "crawler_record/record")
        assert client.wait_for_service(timeout_sec=5.0)

        def call(flag):
            fut = client.call_async(SetBool.Request(data=flag))
            spin_until(ex, fut.done)
            return fut.result()

        r = call(False)
        assert r.success and "closed" in r.message and "lost 0 of" in r.message
        stats = yaml.safe_load((tmp_path / "b" / recording.STATS_FILE).read_text())
        assert stats["lost"] == 0 and stats["topics"]["/odom"]["written"] == 60, stats
        assert "recorder: no message lost" in " ".join(analysis.recorder_notes(tmp_path / "b"))
        bag = read_bag(tmp_path / "b")
        assert bag.notes == []
        assert [m.pose.pose.position.x for _, m in bag.messages["/odom"]] == [0.005 * k for k in range(60)]
        assert [list(m.data) for _, m in bag.messages["/track_cmd"]] == [[k, -k] for k in range(60)]
        assert bag.count("/path") == 1 and len(bag.messages["/path"][0][1].poses) == 20
        offered = {c.topic: c.ext.offered_qos_profiles[0] for c in iter_connections(tmp_path / "b")}
        assert offered["/path"].durability.name == "TRANSIENT_LOCAL"
        assert offered["/odom"].reliability.name == "BEST_EFFORT"
        assert rec.recording_topics["/odom"][1].reliability == ReliabilityPolicy.BEST_EFFORT
        assert rec.recording_topics["/track_cmd"][1].reliability == ReliabilityPolicy.RELIABLE
        # a second session: a new bag, which still holds the latched path
        assert call(True).message.endswith(str(tmp_path / "b_2"))
        assert "already recording" in call(True).message
        odom_pub.publish(_odom(99))
        spin_until(ex, lambda: rec.writer.counts.get("/odom"))
        assert f"closed {tmp_path / 'b_2'}" in call(False).message
        second = read_bag(tmp_path / "b_2")
        assert second.count("/path") == 1 and second.count("/odom") == 1
        assert call(False).message == "not recording"
    finally:
        ex.remove_node(rec)
        rec.on_shutdown()
        rec.destroy_node()


BURST = 900      # more than a queue of 100 holds, less than the preset's 1000


def _burst_recorder(graph, tmp_path):
    ctx, ex, node = graph
    pub = node.create_publisher(Odometry, "odom", QoSProfile(depth=BURST, reliability=ReliabilityPolicy.RELIABLE))
    rec = recorder_node.BagRecorderNode(context=ctx, parameter_overrides=[
        Parameter("output", value=str(tmp_path / "b"))])
    ex.add_node(rec)
    spin_until(ex, lambda: pub.get_subscription_count() and rec.writer is not None)
    for k in range(BURST):            # nothing spins meanwhile: all of it waits in the queue
        pub.publish(_odom(k))
    return ctx, ex, rec


def _let_dds_deliver():
    """DDS moves the samples into the recorder's queue on its own threads, without a spin."""
    time.sleep(min(guard(1.0), 5.0))


def test_a_burst_is_taken_whole_at_one_wake_up_and_nothing_is_lost(graph, tmp_path):
    """A busy CPU lets a backlog pile up: the queue holds it (depth 1000) and one callback of
    the subscription takes all of it, not one sample per executor wait."""
    ctx, ex, rec = _burst_recorder(graph, tmp_path)
    try:
        _let_dds_deliver()
        spin_until(ex, lambda: rec.writer.counts.get("/odom", 0) > 0)
        assert rec.writer.counts["/odom"] == BURST
        assert "lost 0 of" in rec.stop()
        stats = yaml.safe_load((tmp_path / "b" / recording.STATS_FILE).read_text())
        assert stats["topics"]["/odom"] == dict(received=BURST, written=BURST, lost=0, sequence_gaps=0,
                                                dds_lost=0, duplicates=0)
        assert [m.pose.pose.position.x for _, m in read_bag(tmp_path / "b").messages["/odom"]] == \
            [0.005 * k for k in range(BURST)]
    finally:
        ex.remove_node(rec)
        rec.destroy_node()


def test_shutdown_writes_the_backlog_and_ends_while_publishers_go_on(graph, tmp_path):
    """Ctrl-C with a backlog: what was sent before is written; a publisher that keeps sending
    (another process not stopped yet) does not keep the recorder from closing its bag."""
    ctx, ex, rec = _burst_recorder(graph, tmp_path)
    node = ex.get_nodes()[0]
    more = node.create_publisher(Float64MultiArray, "track_cmd", 10)
    going = threading.Event()

    def keep_sending():
        while not going.wait(0.002):
            more.publish(Float64MultiArray(data=[1.0, 1.0]))

    sender = threading.Thread(target=keep_sending)
    try:
        _let_dds_deliver()
        ex.remove_node(rec)
        sender.start()
        t0 = time.monotonic()
        taken = rec.drain()
        took = time.monotonic() - t0
        rec.stop()
        assert taken >= BURST and rec.stats["/odom"].written == BURST and rec.lost() == 0
        assert took < 5.0, f"drain took {took:.1f} s with a publisher going on"
    finally:
        going.set()
        if sender.is_alive():
            sender.join()
        rec.destroy_node()


def test_preset_topics_are_subscribed_at_once_with_the_qos_of_the_nodes(graph, tmp_path):
    from crawler_sm_adrc.nodes.qos import STATE_PUB_QOS
    ctx, ex, node = graph
    rec = recorder_node.BagRecorderNode(context=ctx, parameter_overrides=[
        Parameter("output", value=str(tmp_path / "b")), Parameter("graph_period", value=0.05)])
    ex.add_node(rec)
    try:
        first = dict(rec.recording_topics)      # before any publisher of these topics exists
        assert {"/path", "/odom", "/cmd_vel", "/track_cmd", "/joint_states", "/wheel_odom",
                "/guidance/tracking_error", "/controller/disturbance", "/ground_truth",
                "/diagnostics", "/parameter_events"} <= set(first)
        assert all(q.reliability == ReliabilityPolicy.RELIABLE for _, q in first.values())
        pub = node.create_publisher(Odometry, "odom", STATE_PUB_QOS)     # as the nodes publish
        spin_until(ex, lambda: pub.get_subscription_count() > 0)
        for k in range(50):
            pub.publish(_odom(k))
            ex.spin_once(timeout_sec=0.002)
        spin_until(ex, lambda: rec.writer.counts.get("/odom", 0) >= 50)
        end = time.monotonic() + 0.5                # several graph refreshes with the publisher
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
        assert rec.recording_topics["/odom"][0] is first["/odom"][0] and not rec.qos_switches  # no QoS switch
        rec.stop()
        assert [m.pose.pose.position.x for _, m in read_bag(tmp_path / "b").messages["/odom"]] == \
            [0.005 * k for k in range(50)]
    finally:
        ex.remove_node(rec)
        rec.on_shutdown()
        rec.destroy_node()


def test_parameter_events_are_recorded_without_the_preset(graph, tmp_path):
    ctx, ex, node = graph
    rec = recorder_node.BagRecorderNode(context=ctx, parameter_overrides=[
        Parameter("output", value=str(tmp_path / "b")), Parameter("preset", value=""),
        Parameter("extra_topics", value="/imu")])
    ex.add_node(rec)
    try:
        assert set(rec.recording_topics) == {"/parameter_events"}      # /imu: no publisher, type unknown yet
        node.declare_parameter("gain", 1.0)
        spin_until(ex, lambda: rec.recording_topics["/parameter_events"][0].get_publisher_count() > 0)
        node.set_parameters([Parameter("gain", value=2.0)])
        spin_until(ex, lambda: rec.writer.counts.get("/parameter_events", 0) >= 2)  # declared, set
    finally:
        ex.remove_node(rec)
        rec.on_shutdown()
        rec.destroy_node()
    events = [m for _, m in read_bag(tmp_path / "b").messages["/parameter_events"]
              if m.node == "/test_publisher"]
    assert any(p.name == "gain" and p.value.double_value == 2.0 for e in events for p in e.changed_parameters)


def test_a_bag_holds_the_parameters_of_nodes_started_before_it(graph, tmp_path):
    """A node declared its parameters before the recorder came: the bag still holds them, from
    the recorder's own question (one /parameter_events message per node and bag)."""
    ctx, ex, node = graph
    node.declare_parameter("rate_hz", 100.0)
    rec = recorder_node.BagRecorderNode(context=ctx, parameter_overrides=[
        Parameter("output", value=str(tmp_path / "b")), Parameter("preset", value=""),
        Parameter("extra_topics", value="/imu")])
    ex.add_node(rec)
    try:
        spin_until(ex, lambda: "/test_publisher" in rec.parameter_snapshots and rec.writer.counts.get("/parameter_events", 0))
        spin_until(ex, lambda: rec.recording_topics["/parameter_events"][0].get_publisher_count() > 0)
        node.set_parameters([Parameter("rate_hz", value=50.0)])      # one event received
        spin_until(ex, lambda: rec.writer.counts.get("/parameter_events", 0) >= 2)
        late = Node("late_node", context=ctx)          # received its events, then asked
        ex.add_node(late)
        late.declare_parameter("gain", 1.0)
        own = lambda: rec.writer.counts["/parameter_events"] - rec.stats["/parameter_events"].received  # noqa: E731
        spin_until(ex, lambda: "/late_node" in rec.parameter_snapshots and own() >= 2)   # both answers written
        ex.remove_node(late)
        late.destroy_node()
        # the recorder's own message is written, not received: it is no loss, nor a negative one
        assert rec.lost() == 0 and "lost 0 of" in rec.loss_line(), rec.loss_line()
    finally:
        ex.remove_node(rec)
        rec.on_shutdown()
        rec.destroy_node()
    stats = yaml.safe_load((tmp_path / "b" / recording.STATS_FILE).read_text())
    assert stats["lost"] == 0 and stats["topics"]["/parameter_events"]["lost"] == 0, stats
    assert "recorder: no message lost" in " ".join(analysis.recorder_notes(tmp_path / "b"))
    events = [m for _, m in read_bag(tmp_path / "b").messages["/parameter_events"] if m.node == "/test_publisher"]
    assert len(events) == 2
    assert any(p.name == "rate_hz" and p.value.double_value == 100.0 for p in events[0].new_parameters)


def _recorder_process(out: Path, *extra):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(TOP), os.environ.get("PYTHONPATH", "")])}
    return subprocess.Popen([sys.executable, "-m", "crawler_sm_adrc.tools.record", "-o", str(out),
                             *extra], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)


# The recorder first subscribes best-effort (no publisher seen yet), then switches to reliable:
# the old subscription is dropped only once the new one delivers everything (a mid-run gap
# came from dropping it when the new one was matched on the recorder's side only).
@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_kill_9_loses_at_most_the_last_second(graph, tmp_path, storage):
    ctx, ex, node = graph
    pub = node.create_publisher(Odometry, "odom", 100)
    proc = _recorder_process(tmp_path / "k", "-s", storage)
    try:
        spin_until(ex, lambda: pub.get_subscription_count() > 0, timeout=20.0)
        meta = tmp_path / "k" / "metadata.yaml"
        j = 0
        while not (meta.is_file() and "/odom" in meta.read_text()):
            warm = _odom(j)                              # until the recorder has one: matched
            warm.pose.pose.position.x = -1.0
            j += 1
            pub.publish(warm)
            ex.spin_once(timeout_sec=0.05)
            assert proc.poll() is None
        sent_at = []
        t_end = time.monotonic() + 1.5
        k = 0
        while time.monotonic() < t_end:                  # 100 Hz for 1.5 s
            m = _odom(j + k)                             # stamps go on from the warm-up's
            m.pose.pose.position.x = 0.005 * k
            pub.publish(m)
            sent_at.append(time.monotonic())
            k += 1
            ex.spin_once(timeout_sec=0.0)
            time.sleep(max(0.0, 0.01 - (time.monotonic() - sent_at[-1])))
        killed_at = time.monotonic()
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    bag = read_bag(tmp_path / "k")
    xs = [m.pose.pose.position.x for _, m in bag.messages["/odom"]]
    xs = [x for x in xs if x >= 0.0]
    n = len(xs)
    assert xs == [0.005 * i for i in range(n)]          # a prefix: nothing missing in between
    lost_s = killed_at - sent_at[n - 1]
    assert lost_s <= 1.0, f"{len(sent_at) - n} messages ({lost_s:.2f} s) lost"
    stats = yaml.safe_load((tmp_path / "k" / recording.STATS_FILE).read_text())   # <= 1 s old
    # none of the 100 Hz run lost (the prefix above); warm-up messages, sent while the recorder
    # still subscribed best-effort, may be, and are then counted
    assert stats["topics"]["/odom"]["received"] > 0 and stats["lost"] <= j, (stats, j)
    if storage == "mcap":                               # the other reader opens it too
        from mcap.reader import make_reader
        with open(bag.files[0], "rb") as f:
            theirs = [m.log_time for _, ch, m in make_reader(f).iter_messages() if ch.topic == "/odom"]
        mine = [t for t, _ in bag.messages["/odom"]]
        assert theirs == mine
    run = analysis.analyse(tmp_path / "k", path_file=str(TOP / "config/paths/u_path.csv"))
    assert run.metrics["whole"]["samples"] == bag.count("/odom")
    print(f"kill -9 ({storage}): {len(sent_at) - n} of {len(sent_at)} messages lost, "
          f"the last {lost_s:.2f} s")


def test_sigint_closes_the_bag(graph, tmp_path):
    ctx, ex, node = graph
    pub = node.create_publisher(Odometry, "odom", 10)
    proc = _recorder_process(tmp_path / "c", "--split-duration", "0.5", "--topics", "/extra_topic")
    extra = node.create_publisher(Float64MultiArray, "/extra_topic", 10)
    try:
        spin_until(ex, lambda: pub.get_subscription_count() > 0 and extra.get_subscription_count() > 0,
                   timeout=20.0)
        for k in range(120):
            pub.publish(_odom(k))
            extra.publish(Float64MultiArray(data=[float(k)]))
            ex.spin_once(timeout_sec=0.01)

        def all_received():     # the stats file the recorder rewrites (at most 1 s old)
            f = tmp_path / "c" / recording.STATS_FILE
            topics = (yaml.safe_load(f.read_text()) or {}).get("topics", {}) if f.is_file() else {}
            return all(topics.get(t, {}).get("received", 0) >= 120 for t in ("/odom", "/extra_topic"))
        spin_until(ex, all_received, timeout=20.0)      # however long this machine takes
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    bag = read_bag(tmp_path / "c")
    assert bag.notes == [] and len(bag.files) >= 2        # closed files, split by duration
    assert bag.count("/odom") == 120 and bag.count("/extra_topic") == 120
    assert bag.listed_counts["/odom"] == 120


def test_print_ros2_command_and_bad_preset(tmp_path, capsys):
    assert record_cli.main(["crawler_record", "--print-ros2-command", "-o", "trial"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("ros2 bag record") and "-o trial" in out and "guidance/tracking_error" in out
    assert "--qos-profile-overrides-path record_qos.yaml" in out
    assert "#   /path:\n#     history: keep_last\n#     depth: 1\n#     reliability: reliable\n" \
           "#     durability: transient_local\n" in out
    bad = tmp_path / "bad.yaml"
    bad.write_text("topics:\n  - {name: odom, type: Odometry, qos: {reliability: maybe}}\n")
    with pytest.raises(ValueError, match="type must look like.*reliability must be one of"):
        recording.load_preset(bad)


def test_sil_run_recorded_and_reported(tmp_path, monkeypatch):
    """A SIL run (three nodes over DDS) recorded by crawler_record in its own context: the bag
    holds what the nodes published, and the report's metrics equal the SIL runner's."""
    from crawler_sm_adrc.core import simulate
    from crawler_sm_adrc.sil import run as sil_run
    from crawler_sm_adrc.sil.recorder import SilCollector

    monkeypatch.setattr(sil_run, "_RUN_IDS", itertools.count(7))
    ns = f"/sil_{os.getpid()}_7"
    preset = tmp_path / "preset.yaml"     # the package preset, with queues for a 7x-real-time run
    preset.write_text((TOP / recording.PRESET).read_text().replace("depth: 100", "depth: 20000"))
    ctx = Context()
    rclpy.init(context=ctx, args=["x", "--ros-args", "-r", f"__ns:={ns}", "-r", f"/diagnostics:={ns}/diagnostics"])
    rec = recorder_node.BagRecorderNode(context=ctx, parameter_overrides=[
        Parameter("output", value=str(tmp_path / "sil")), Parameter("preset", value=str(preset))])
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(rec)
    stop = threading.Event()
    spinner = threading.Thread(target=lambda: [ex.spin_once(timeout_sec=0.02) for _ in iter(stop.is_set, True)])
    spinner.start()
    matched = SilCollector.matched
    sil_topics = ("odom", "ground_truth", "cmd_vel", "track_cmd", "joint_states",
                  "guidance/tracking_error", "controller/disturbance")

    def both_matched(self):
        # Start the run only once the SIL's own participant has discovered crawler_record's
        # subscriptions (a volatile publisher drops what it sends before that) and vice versa.
        def heard(t):
            name = f"{ns}/{t}"
            return (name in rec.recording_topics and rec.recording_topics[name][0].get_publisher_count() > 0
                    and any(i.node_name == recorder_node.NAME for i in self.node.get_subscriptions_info_by_topic(name)))
        if not (matched(self) and all(heard(t) for t in sil_topics)):
            return False
        # the graph shows an endpoint a moment before the writer has matched it: settle
        heard_at.setdefault("t", time.monotonic())
        return time.monotonic() - heard_at["t"] > 0.3

    heard_at = {}

    monkeypatch.setattr(SilCollector, "matched", both_matched)
    try:
        result = sil_run.run_sil("u", timeout=None, stall_timeout=60.0,
                                 sim_config=simulate.SimConfig(t_max=10.0))
        # the recorder takes the run's last messages when its thread gets to them: waited for
        want = {f"{ns}/{t}": len(result.topics[k]["t"]) for t, k in (
            ("ground_truth", "ground_truth"), ("odom", "odom"), ("joint_states", "joint_states"),
            ("controller/disturbance", "disturbance"), ("guidance/tracking_error", "tracking_error"))}
        deadline = time.monotonic() + guard(30.0)
        while time.monotonic() < deadline and not all(
                name in rec.stats and rec.stats[name].received >= n for name, n in want.items()):
            time.sleep(0.05)
    finally:
        stop.set()
        spinner.join()
        rec.on_shutdown()
        ex.remove_node(rec)
        rec.destroy_node()
        ctx.try_shutdown()
    bag = read_bag(tmp_path / "sil")
    gt = bag.messages[f"{ns}/ground_truth"]
    ref = result.topics["ground_truth"]
    assert len(gt) == len(ref["t"])
    np.testing.assert_array_equal([m.pose.pose.position.x for _, m in gt], ref["x"])
    for topic, key in (("odom", "odom"), ("joint_states", "joint_states"),
                       ("controller/disturbance", "disturbance"), ("guidance/tracking_error", "tracking_error")):
        assert bag.count(f"{ns}/{topic}") == len(result.topics[key]["t"]), topic
    # commands: the same, plus the final zero each node sends at shutdown (after the SIL's own
    # recorder had stopped listening)
    cmds = [list(m.data) for _, m in bag.messages[f"{ns}/track_cmd"]]
    n = len(result.topics["track_cmd"]["t"])
    np.testing.assert_array_equal(np.array(cmds[:n]).T, [result.topics["track_cmd"]["left"],
                                                        result.topics["track_cmd"]["right"]])
    assert len(cmds) - n <= 1 and all(c == [0.0, 0.0] for c in cmds[n:])
    run = analysis.analyse(tmp_path / "sil", path_file=str(result.path_name))
    assert run.source == f"{ns}/ground_truth"
    for section in ("whole", "converged"):
        for k in metrics.STAT_KEYS:
            assert run.metrics[section][k] == pytest.approx(result.metrics[section][k], rel=1e-9, abs=1e-12), k
    assert run.diagnostics and run.disturbance and run.tracks
    # guidance_node published its path_file on path (latched): the bag alone is reportable
    assert bag.count(f"{ns}/path") == 1
    alone = analysis.analyse(tmp_path / "sil")
    assert alone.metrics["whole"] == pytest.approx(run.metrics["whole"], rel=1e-12, abs=1e-15)


def test_topic_stats_count_sequence_gaps_and_unwritten():
    st = recording.TopicStats()
    for seq in (1, 2, 3, 7, 8):                          # 4, 5, 6 never arrived
        st.received += 1
        st.on_sequence(seq, publishers=1)
    st.written = 4                                       # one delivered but not written
    assert st.seq_gaps == 3 and st.lost == 4
    two = recording.TopicStats()
    for seq in (1, 1, 2, 5, 2):                          # two publishers: numbers interleave
        two.on_sequence(seq, publishers=2)
    assert two.seq_gaps == 0                             # not attributable: not counted
    came_and_went = recording.TopicStats()                # /diagnostics as nodes shut down:
    for seq, pubs in ((10, 3), (11, 2), (4, 1), (12, 1), (5, 1)):   # the graph reads 1 too soon
        came_and_went.on_sequence(seq, publishers=pubs)
    assert came_and_went.seq_gaps == 0


def test_qos_switch_waits_until_the_new_subscription_delivers_everything():
    sw = recorder_node._Switch()
    assert not sw.verified(100.0)                        # nothing through the new one yet
    sw.recorded.extend([(10.0, "a"), (10.1, "b")])
    sw.delivered.add("b")                                # "a" went through the old one only
    assert not sw.verified(11.0) and not sw.delivered    # missed one: verification restarts
    sw.recorded.extend([(12.0, "c"), (12.01, "d")])
    sw.delivered.update({"c", "d"})
    assert not sw.verified(12.05)                        # too recent to judge
    assert sw.verified(12.5)
