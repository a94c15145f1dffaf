"""nodes/parameters.py: the parameter gate over real parameter services (declare, validate, apply)."""

from __future__ import annotations

import dataclasses
import math

import pytest

from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.parameter import Parameter

from crawler_sm_adrc.core import params as param_specs
from crawler_sm_adrc.nodes.base import CrawlerNode


@dataclasses.dataclass(frozen=True)
class Demo:
    """A parameter set shaped like the core's: ranges, a choice, an int, a cross-field check."""

    k1: float = param_specs.positive(1.0, unit="1/s", doc="first gain")
    k2: float = param_specs.spec(2.0, lo=0.0, hi=10.0, doc="second gain")
    mode: str = param_specs.spec("voltage", choices=("voltage", "speed"), doc="output")
    n: int = param_specs.spec(3, lo=1, doc="count")

    def __post_init__(self):
        if self.k2 < self.k1:
            raise ValueError(f"k2 ({self.k2}) must be >= k1 ({self.k1})")


class DemoNode(CrawlerNode):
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
    with pytest.raises(param_specs.ParameterError, match=r"demo: linear: 'k1' must be > 0.0"):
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


def test_given_values_no_group_takes_are_named_and_dropped(harness):
    node = harness.add(DemoNode(context=harness.context, parameter_overrides=[
        Parameter("linear.kk", value=2.0), Parameter("odom_frame", value="odom"),
        Parameter("linear.k1", value=2.0), Parameter("unknown_parameters", value="warn")]))
    assert node.check_unknown_parameters() == ["linear.kk"]    # odom_frame: shared, not reported
    assert not node.has_parameter("linear.kk") and not node.has_parameter("odom_frame")
    assert node.get_parameter("linear.k1").value == 2.0


def test_an_unknown_parameter_given_to_the_node_alone_refuses_to_start(harness):
    node = harness.add(DemoNode(context=harness.context, parameter_overrides=[
        Parameter("linear.kk1", value=2.0)]))
    with pytest.raises(param_specs.ParameterError, match=r"unknown parameter: 'linear.kk1' "
                       r"\(parameter_overrides; did you mean 'linear.k1'\?\).*unknown_parameters: warn"):
        node.check_unknown_parameters()
