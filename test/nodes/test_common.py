"""nodes/common.py: parameter gate over real parameter services, diagnostics, watchdog, helpers."""

from __future__ import annotations

import dataclasses
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.clock import ClockType, ROSClock
from rclpy.parameter import Parameter
from rclpy.time import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from std_msgs.msg import Float64MultiArray

from crawler_sm_adrc.core import params as P
from crawler_sm_adrc import interfaces as I
from crawler_sm_adrc.nodes import common as C

ROOT = Path(__file__).resolve().parents[2]


@dataclasses.dataclass(frozen=True)
class Demo:
    """A parameter set shaped like the core's: ranges, a choice, an int, a cross-field check."""

    k1: float = P.positive(1.0, unit="1/s", doc="first gain")
    k2: float = P.spec(2.0, lo=0.0, hi=10.0, doc="second gain")
    mode: str = P.spec("voltage", choices=("voltage", "speed"), doc="output")
    n: int = P.spec(3, lo=1, doc="count")

    def __post_init__(self):
        if self.k2 < self.k1:
            raise ValueError(f"k2 ({self.k2}) must be >= k1 ({self.k1})")


class DemoNode(C.CrawlerNode):
    def __init__(self, **kwargs):
        super().__init__("demo", **kwargs)
        self.lin = self.declare_group(Demo, "linear", read_only=("n",))
        self.top = self.declare_group(Demo)


def _msgs(*pairs):
    return [Parameter(n, value=v).to_parameter_msg() for n, v in pairs]


def test_declare_uses_dataclass_defaults_descriptors_and_overrides(harness):
    node = harness.add(DemoNode(context=harness.context,
                                parameter_overrides=[Parameter("linear.k1", value=2),
                                                     Parameter("linear.k2", value=4.0)]))
    assert node.lin == Demo(k1=2.0, k2=4.0)  # the integer override became a double
    assert node.top == Demo()
    d = node.describe_parameter("linear.k1")
    assert d.description == "first gain [1/s]"
    assert d.additional_constraints == "> 0.0"
    assert d.floating_point_range[0].from_value == 0.0
    assert math.isinf(d.floating_point_range[0].to_value)
    assert node.describe_parameter("mode").additional_constraints == "one of voltage, speed"
    assert node.describe_parameter("linear.n").read_only


def test_invalid_startup_value_names_the_field(harness):
    with pytest.raises(P.ParameterError, match=r"demo: linear: 'k1' must be > 0.0"):
        DemoNode(context=harness.context, parameter_overrides=[Parameter("linear.k1", value=-1.0)])


def test_set_parameters_refuses_the_whole_request(harness):
    node = harness.add(DemoNode(context=harness.context))
    res = harness.call(SetParameters, "/demo/set_parameters", SetParameters.Request(
        parameters=_msgs(("linear.k1", 1.5), ("linear.k2", -1.0))))
    assert [r.successful for r in res.results] == [False, False]
    assert all("'k2' must be >= 0.0" in r.reason for r in res.results)
    assert node.get_parameter("linear.k1").value == 1.0  # the valid half was not applied
    assert node.parameter_gate.take_pending() is None


@pytest.mark.parametrize("pairs, reason", [
    ((("linear.k1", float("nan")),), "out of range"),            # rclpy's range check
    ((("k2", float("nan")),), "out of range"),
    ((("mode", "torque"),), "must be one of"),
    ((("linear.k1", "fast"),), "must be DOUBLE"),
    ((("linear.n", 4),), "read-only"),
    ((("k1", 5.0),), "k2 (2.0) must be >= k1 (5.0)"),             # cross-field, __post_init__
])
def test_each_kind_of_invalid_set_is_refused_with_a_reason(harness, pairs, reason):
    node = harness.add(DemoNode(context=harness.context))
    res = harness.call(SetParameters, "/demo/set_parameters",
                       SetParameters.Request(parameters=_msgs(*pairs, ("linear.k2", 3.0))))
    assert not any(r.successful for r in res.results)
    assert reason in res.results[0].reason or "must be finite" in res.results[0].reason
    assert node.get_parameter("linear.k2").value == 2.0


def test_an_undeclared_name_fails_alone(harness):
    node = harness.add(DemoNode(context=harness.context))
    res = harness.call(SetParameters, "/demo/set_parameters", SetParameters.Request(
        parameters=_msgs(("odom_frame", "odom"), ("linear.k2", 3.0))))
    assert [r.successful for r in res.results] == [False, True]
    assert "odom_frame" in res.results[0].reason
    assert node.parameter_gate.take_pending().groups == {"linear": Demo(k2=3.0)}


def test_a_read_only_parameter_at_its_current_value_is_a_no_op(harness):
    node = harness.add(DemoNode(context=harness.context))   # as `ros2 param load` of the start file
    res = harness.call(SetParameters, "/demo/set_parameters", SetParameters.Request(
        parameters=_msgs(("linear.n", 3), ("linear.k2", 4.0))))
    assert [r.successful for r in res.results] == [True, True]
    assert node.parameter_gate.take_pending().groups == {"linear": Demo(k2=4.0)}


def test_valid_request_is_staged_then_applied_between_steps(harness):
    node = harness.add(DemoNode(context=harness.context))
    # k1 -> 5 alone would violate k2 >= k1; as one request with k2 -> 6 it is valid.
    res = harness.call(SetParameters, "/demo/set_parameters", SetParameters.Request(
        parameters=_msgs(("k1", 5), ("k2", 6.0), ("mode", "speed"))))
    assert all(r.successful for r in res.results), [r.reason for r in res.results]
    assert node.parameter_gate.applied("") == Demo()  # nothing changes until the apply step
    changes = node.parameter_gate.take_pending()
    assert changes.groups == {"": Demo(k1=5.0, k2=6.0, mode="speed")}
    assert changes.describe() == "k1: 1 -> 5, k2: 2 -> 6, mode: 'voltage' -> 'speed'"
    assert node.parameter_gate.take_pending() is None


def test_atomic_service_and_local_set_use_the_same_validation(harness):
    node = harness.add(DemoNode(context=harness.context))
    res = harness.call(SetParametersAtomically, "/demo/set_parameters_atomically",
                       SetParametersAtomically.Request(
                           parameters=_msgs(("linear.k1", 0.5), ("linear.k2", 11.0))))
    assert not res.result.successful and "'k2' must be <= 10.0" in res.result.reason
    r = node.set_parameters([Parameter("linear.k1", value=0.0)])[0]
    assert not r.successful and "'k1' must be > 0.0" in r.reason
    assert node.parameter_gate.applied("linear") == Demo()


def test_diagnostics_publish_on_change_with_values(harness):
    node = harness.add(DemoNode(context=harness.context))
    got = harness.collect(DiagnosticArray, "/diagnostics", 10)
    node.diagnostics.values_fn = lambda: {"ignored": 3}
    harness.spin_for(0.3)
    got.clear()
    t0 = time.monotonic()
    node.diagnostics.update(C.Diagnostics.WARN, "odom stale", {"odom_age": 0.25})
    assert harness.spin_until(lambda: any(s.message == "odom stale" for a in got for s in a.status), 2.0)
    assert time.monotonic() - t0 < 0.5  # at once, not at the next 1 Hz tick
    status = [s for a in got for s in a.status if s.message == "odom stale"][0]
    assert status.level == DiagnosticStatus.WARN and status.name == "demo"
    assert {kv.key: kv.value for kv in status.values} == {"odom_age": "0.25", "ignored": "3"}


def _ros_clock(t: float) -> ROSClock:
    clock = ROSClock()
    clock._set_ros_time_is_active(True)
    clock.set_ros_time_override(Time(nanoseconds=int(t * 1e9), clock_type=ClockType.ROS_TIME))
    return clock


def test_watchdog_follows_the_node_clock():
    clock = _ros_clock(100.0)
    w = C.Watchdog(clock, 0.2)
    assert w.stale() and w.age() == math.inf
    w.feed()
    clock.set_ros_time_override(Time(seconds=100.15, clock_type=ClockType.ROS_TIME))
    assert not w.stale() and w.age() == pytest.approx(0.15)
    clock.set_ros_time_override(Time(seconds=100.25, clock_type=ClockType.ROS_TIME))
    assert w.stale()
    w.feed()
    clock.set_ros_time_override(Time(seconds=50.0, clock_type=ClockType.ROS_TIME))
    assert w.stale()  # time jumped back: not trusted until fed again


floats = st.floats(allow_nan=True, allow_infinity=True)


@given(st.lists(floats, max_size=6), floats)
def test_finite_matches_math_isfinite(values, scalar):
    assert C.finite(values, scalar) == (all(map(math.isfinite, values)) and math.isfinite(scalar))


def test_labelled_array_messages():
    msg = C.labelled_array(("left", "right"), (1.0, -2.0))
    assert [d.label for d in msg.layout.dim] == ["left", "right"]
    assert I.unpack_array(msg, ("right", "left")) == [-2.0, 1.0]
    assert I.unpack_array(Float64MultiArray(data=[3.0, 4.0]), ("left", "right")) == [3.0, 4.0]
    with pytest.raises(ValueError, match="lacks"):
        I.unpack_array(C.labelled_array(("a", "b"), (1, 2)), ("left", "right"))
    with pytest.raises(ValueError, match="labels"):
        C.labelled_array(("left",), (1.0, 2.0))


def test_reject_counter_counts_per_topic(harness):
    node = harness.add(DemoNode(context=harness.context))
    node.rejects.reject("odom", "NaN")
    node.rejects.reject("odom", "NaN")
    node.rejects.reject("cmd_vel", "inf")
    assert node.rejects.counts == {"odom": 2, "cmd_vel": 1} and node.rejects.total == 3


_SCRIPT = textwrap.dedent("""
    import sys
    from std_msgs.msg import String
    from crawler_sm_adrc.nodes import common as C

    class Last(C.CrawlerNode):
        def __init__(self):
            super().__init__("last_words")
            self.pub = self.create_publisher(String, "last_words", C.COMMAND_QOS)
            self.create_timer(0.05, lambda: self.pub.publish(String(data="alive")))

        def on_shutdown(self):
            self.pub.publish(String(data="bye"))
            C.wait_acked(self.pub)

    sys.exit(C.run_node(Last, sys.argv))
""")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_run_node_calls_on_shutdown_before_destroying(harness, sig):
    from std_msgs.msg import String
    got = harness.collect(String, "last_words", C.COMMAND_QOS)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-c", _SCRIPT], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        assert harness.spin_until(lambda: any(m.data == "alive" for m in got), 20.0)
        proc.send_signal(sig)
        assert harness.spin_until(lambda: any(m.data == "bye" for m in got), 5.0)
        assert proc.wait(10) == 0, proc.stdout.read().decode()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


# --- core/gainfile.py (gain files; no rclpy) -----------------------------------------------------------------

from crawler_sm_adrc.core.smadrc import ChannelGains  # noqa: E402
from crawler_sm_adrc.core import gainfile as G  # noqa: E402


@pytest.mark.parametrize("name", ["u_sma", "u_psma", "u_spsma", "v_sma", "v_psma", "v_spsma"])
def test_the_paper_gain_files_load_complete(name):
    linear, angular = G.load_gains_file(ROOT / "config" / "gains" / f"{name}.yaml")
    assert isinstance(linear, ChannelGains) and isinstance(angular, ChannelGains)
    text = (ROOT / "config" / "gains" / f"{name}.yaml").read_text()
    assert "PAPER" in text and "THE AUTHORS' robot" in text


@settings(max_examples=30, deadline=None)
@given(st.floats(1.0, 500.0), st.floats(1.0, 50.0), st.floats(0.05, 0.95))
def test_dump_then_load_round_trips(k1, b0, gamma):
    lin, ang = ChannelGains(k1=k1, b0=b0), ChannelGains(gamma=gamma)
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        path = G.write_gains_file(Path(d) / "g.yaml", lin, ang, header="tuned\nby a test")
        assert G.load_gains_file(path) == (lin, ang)
        assert path.read_text().startswith("# tuned\n# by a test\ncontroller_node:")


def test_gain_parameters_refuse_strays_and_name_every_problem():
    flat = {f"{ch}.{n}": 1.0 for ch in ("linear", "angular") for n in ("k1", "k2")}
    with pytest.raises(P.ParameterError) as e:
        G.gains_from_parameters({**flat, "use_sim_time": True, "linear.kk": 2.0}, where="f")
    msg = str(e.value)
    assert "only linear.* and angular.*" in msg and "use_sim_time" in msg
    assert "f: linear: unknown parameter 'kk'" in msg and "missing parameter 'beta3'" in msg
    lin, _ = G.gains_from_parameters(flat, require_all=False)
    assert lin == ChannelGains(k1=1.0, k2=1.0)
