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

from crawler_sm_adrc.nodes.parameters import ParameterGate


class WholeSetParameterServices:
    """The node's SetParameters and SetParametersAtomically services, each request checked as a
    whole first (:meth:`ParameterGate.refuse_reason`, the core's wording).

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
        reason = self._gate.refuse_reason(parameters)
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
                if node.describe_parameter(p.name).read_only and gate.unchanged(p):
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
