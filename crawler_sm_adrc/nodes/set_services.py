"""The node's SetParameters services, each request checked as a whole first.

rclpy's SetParameters service (``ros2 param set``, ``ros2 param load``) sets a request's
parameters one at a time, each through the callbacks alone: a ``ros2 param load`` of
config/params.yaml (Jazzy sends every node section of the file merged, another node's
``rate_hz`` and ``cmd_timeout`` among them) would apply part of it. Here a request with one
invalid value, or naming parameters the node does not have, is refused whole, with the core's
wording; a valid one is applied as rclpy would (the gate's callbacks, one parameter at a time).
"""

from __future__ import annotations

from typing import Sequence

from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.exceptions import ParameterNotDeclaredException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_parameters

from crawler_sm_adrc.core import params as param_specs
from crawler_sm_adrc.nodes.parameters import SHARED_PARAMETERS, ParameterGate


def refuse_reason(node: Node, gate: ParameterGate, parameters: Sequence[Parameter]) -> str | None:
    """Why the whole list would be refused (read-only, wrong type, invalid value).

    A name the node does not declare is a reason too (but for the ``/**`` names
    config/params.yaml shares, which fail alone, as in rclpy): Jazzy's ``ros2 param load
    /controller_node params.yaml`` sends every node section of the file merged in a random
    order (another node's ``rate_hz``, ``cmd_timeout``); such a request is refused whole.
    """
    problems, changes, foreign = [], {}, []
    for p in parameters:
        try:
            d = node.describe_parameter(p.name)
        except ParameterNotDeclaredException:
            if p.name not in SHARED_PARAMETERS:
                foreign.append(p.name)
            continue
        if d.read_only:
            if not unchanged(node, p):
                problems.append(f"parameter '{p.name}' is read-only (set it at start)")
        elif not d.dynamic_typing and p.type_.value != d.type:
            problems.append(f"parameter '{p.name}' must be {Parameter.Type(d.type).name}, "
                            f"got {p.type_.name}")
        elif gate.owns(p.name):
            changes[p.name] = p.value
    if foreign:
        problems.append(f"{node.get_name()} has no parameter{'s' if len(foreign) > 1 else ''} "
                        f"{sorted(foreign)}: is this another node's file? (ros2 param load "
                        f"merges every node section of a file; load a gains file, or "
                        f"ros2 param set)")
    if not problems and changes:
        try:
            gate.candidate(changes)
        except param_specs.ParameterError as exc:
            problems.append(str(exc))
    return "; ".join(problems) or None


def unchanged(node: Node, p: Parameter) -> bool:
    """True if ``p`` has the declared parameter's current type and value (a no-op set)."""
    try:
        cur = node.get_parameter(p.name)
    except ParameterNotDeclaredException:
        return False
    return cur.type_ == p.type_ and cur.value == p.value


class WholeSetParameterServices:
    """The node's SetParameters and SetParametersAtomically services, each request checked as a
    whole first (:func:`refuse_reason`, the core's wording).

    rclpy's ParameterService keeps the other four services; its two set services are destroyed
    and created again here under the same names and types (``ros2 param`` and rqt work
    unchanged).
    """

    def __init__(self, node: Node, gate: ParameterGate):
        self._node, self._gate = node, gate
        for srv in list(node.services):
            if srv.srv_type in (SetParameters, SetParametersAtomically):
                node.destroy_service(srv)
        name = node.get_name()
        node.create_service(SetParameters, f"{name}/set_parameters", self._set,
                            qos_profile=qos_profile_parameters)
        node.create_service(SetParametersAtomically, f"{name}/set_parameters_atomically",
                            self._set_atomically, qos_profile=qos_profile_parameters)

    def _refused(self, parameters: Sequence[Parameter]) -> str | None:
        reason = refuse_reason(self._node, self._gate, parameters)
        if reason:
            self._node.get_logger().warning(f"parameter set refused whole: {reason}")
            return f"refused whole: {reason}"
        return None

    def _set(self, request, response):
        node, gate = self._node, self._gate
        parameters = [gate.coerce(Parameter.from_parameter_msg(p)) for p in request.parameters]
        reason = self._refused(parameters)
        if reason:
            response.results = [SetParametersResult(successful=False, reason=reason)
                                for _ in parameters]
            return response
        with gate.batch(parameters):
            for p in parameters:
                if not node.has_parameter(p.name):   # rclpy's own reason would not name it
                    response.results.append(SetParametersResult(
                        successful=False, reason=f"parameter '{p.name}' is not declared by "
                                                 f"{node.get_name()}"))
                    continue
                if node.describe_parameter(p.name).read_only and unchanged(node, p):
                    # `ros2 param load` of the file the node started with: not a change
                    response.results.append(SetParametersResult(
                        successful=True, reason="read-only, value unchanged"))
                    continue
                try:
                    result = node.set_parameters_atomically([p])
                except ParameterNotDeclaredException as exc:
                    result = SetParametersResult(successful=False, reason=str(exc))
                response.results.append(result)
        return response

    def _set_atomically(self, request, response):
        node, gate = self._node, self._gate
        parameters = [gate.coerce(Parameter.from_parameter_msg(p)) for p in request.parameters]
        reason = self._refused(parameters)   # the core's wording, before rclpy's range check
        if reason:
            response.result = SetParametersResult(successful=False, reason=reason)
            return response
        try:
            response.result = node.set_parameters_atomically(parameters)
        except ParameterNotDeclaredException as exc:
            response.result = SetParametersResult(successful=False, reason=str(exc))
        return response
