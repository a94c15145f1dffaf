"""Software in the loop: sim_node + guidance_node + controller_node over DDS, in one process.

:func:`run_sil` starts the three nodes from one parameter YAML (their sections and ``/**``) plus
a recorder node, on sim time published by sim_node in lock-step with the controller, runs one
path to its end faster than real time, and returns what the nodes PUBLISHED (odom,
ground_truth, cmd_vel, track_cmd, guidance/tracking_error, controller/disturbance,
joint_states) as arrays, with the paper's metrics computed from ground_truth by the core's
:func:`metrics.errors_along_path` and :func:`metrics.tracking_metrics`.

The run ends as core/simulate.py ends one (its :class:`SimConfig`): at the path's end once the
robot has stopped (or ``settle_time`` after the end), when the true lateral error exceeds
``diverge_distance``, or at ``t_max`` of sim time; a wall-clock ``timeout`` bounds it too.
:func:`run_core` runs the same configuration through core/simulate.py alone, for comparison.

Each run gets its own rclpy context and a unique namespace (``/clock`` and ``/diagnostics``
remapped into it), so runs in one process, or other ROS programs in the same domain, never
see each other's topics.

With ``can=True`` the controller's commands reach the plant through CAN instead:
controller_node -> track_cmd -> can_bridge_node -> command frames on a python-can ``virtual``
bus (a channel of its own per run) -> the bridge's lock-step simulated M8 board
(:class:`~crawler_sm_adrc.nodes.can_bridge_node.LockstepBoard`) -> ``m8_board/motor_input`` ->
sim_node (its ``track_cmd`` remapped there), and back: sim_node's encoder readings
(``joint_states`` remapped to ``m8_board/encoders``) -> feedback frames -> bridge ->
``joint_states`` and ``wheel_odom``. sim_node's own dead reckoning goes to ``sim/wheel_odom``.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import os
import time
import uuid
from pathlib import Path as FilePath
from typing import Any, Mapping

import numpy as np

from crawler_sm_adrc import interfaces as I
from crawler_sm_adrc.core import metrics
from crawler_sm_adrc.core import params as P
from crawler_sm_adrc.core.guidance import Guidance, GuidanceParams
from crawler_sm_adrc.core.paths import Path, PathParams, load_waypoints
from crawler_sm_adrc.core.resources import config_path, resolve

_RUN_IDS = itertools.count()

#: What the recorder keeps, per topic: the column names (after 't').
COLUMNS = {
    "odom": ("x", "y", "theta", "v", "omega"),
    "ground_truth": ("x", "y", "theta", "v", "omega"),
    "cmd_vel": ("v_d", "omega_d"),
    "track_cmd": ("left", "right"),
    "tracking_error": ("lateral", "longitudinal", "heading", "progress"),
    "disturbance": ("linear", "angular"),
    "joint_states": ("v_left", "v_right", "i_left", "i_right"),
    "wheel_odom": ("x", "y", "theta", "v", "omega"),
}
#: The nodes a run can start (can_bridge_node in CAN mode only).
NODE_NAMES = ("sim_node", "guidance_node", "controller_node", "can_bridge_node")
#: Recorded in CAN mode only: what the simulated board applied, and sim_node's own dead reckoning.
CAN_COLUMNS = {
    "motor_input": ("left", "right"),
    "sim_wheel_odom": ("x", "y", "theta", "v", "omega"),
}
#: sim_node's remaps in CAN mode: its input comes from the board, its encoders go to the board.
CAN_SIM_REMAPS = {"track_cmd": "m8_board/motor_input", "joint_states": "m8_board/encoders",
                  "wheel_odom": "sim/wheel_odom"}


# ---------------------------------------------------------------------------------------------
# Configuration: one YAML for the nodes and for the core comparison

@dataclasses.dataclass(frozen=True)
class SilConfig:
    """What a run needs from the parameter file, after the caller's overrides."""

    params_file: FilePath
    path_file: FilePath
    path: Path
    guidance: GuidanceParams
    gains_file: FilePath | None
    sim: dict[str, Any]            # sim_node parameters (flat ROS names)
    controller: dict[str, Any]     # controller_node parameters
    rate_hz: float                 # controller rate: sim_node's dt is its period
    #: each node's own section of the file (flat ROS names, without '/**'): the run's nodes live
    #: in a namespace of their own, where rcl would not match the file's plain node names
    sections: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)


def _section(doc, node: str, where: str) -> dict[str, Any]:
    try:
        return P.ros_parameters(doc, node, where=where)
    except P.ParameterError:
        if isinstance(doc, Mapping) and "/**" not in doc and node not in doc:
            return {}
        raise


def _pick(cls, flat: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    names = {f.name for f in dataclasses.fields(cls)}
    p = prefix + "." if prefix else ""
    return {k[len(p):]: v for k, v in flat.items() if k.startswith(p) and k[len(p):] in names}


def _own_section(doc, node: str) -> dict[str, Any]:
    """``node``'s own ``ros__parameters`` (flat), without ``/**`` (which rcl matches anyway)."""
    if not isinstance(doc, Mapping):
        return {}
    out: dict[str, Any] = {}
    for key in (node, "/" + node):
        section = doc.get(key)
        if isinstance(section, Mapping) and isinstance(section.get("ros__parameters"), Mapping):
            out.update(P.flatten(section["ros__parameters"]))
    return out


def load_config(path: str | os.PathLike = "u", params_file: str | os.PathLike | None = None,
                gains_file: str | os.PathLike | None = None, seed: int | None = None,
                terrain: str | None = None) -> SilConfig:
    """Read the parameter file and apply the run's choices (path, gains, seed, terrain)."""
    pf = FilePath(params_file).expanduser().resolve() if params_file else config_path("params.yaml")
    where = str(pf)
    doc = P.load_yaml(pf)
    g_flat = _section(doc, "guidance_node", where)
    c_flat = _section(doc, "controller_node", where)
    s_flat = _section(doc, "sim_node", where)
    guidance = P.validate(GuidanceParams, _pick(GuidanceParams, g_flat), where=f"{where}: guidance_node")
    path_params = P.validate(PathParams, _pick(PathParams, g_flat, "path"), where=f"{where}: guidance_node")
    path_file = I.resolve_path_file(path)
    track = Path(load_waypoints(path_file), spacing=path_params.spacing, smooth=path_params.smooth)
    rate = float(c_flat.get("rate_hz", 100.0))
    if not (math.isfinite(rate) and rate > 0):
        raise P.ParameterError(f"{where}: controller_node rate_hz must be > 0, got {rate!r}")
    controller = {k: v for k, v in c_flat.items() if not k.startswith(("/", "use_sim_time"))}
    if gains_file is not None:
        controller["gains_file"] = str(I.find_file(gains_file, "gains file"))
    g = controller.get("gains_file") or None
    sim = dict(s_flat)
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        sim["terrain_seed"] = sim["sensor_seed"] = seed
    if terrain is not None:
        sim["terrain"] = str(terrain)
    return SilConfig(params_file=pf, path_file=path_file, path=track, guidance=guidance,
                     gains_file=resolve(g) if g else None, sim=sim, controller=controller,
                     rate_hz=rate, sections={n: _own_section(doc, n) for n in NODE_NAMES})


def start_pose(track: Path, sim_config=None) -> tuple[float, float, float]:
    """The paper's start as core/simulate.py places it: ``initial_offset`` left of the start."""
    from crawler_sm_adrc.core import simulate

    cfg = sim_config if sim_config is not None else simulate.SimConfig()
    return simulate.start_pose(simulate.Scenario(path=track, sim=cfg))


# ---------------------------------------------------------------------------------------------
# The run

@dataclasses.dataclass
class SilResult:
    """What the nodes published during one run, as arrays, and the metrics of the true pose.

    ``topics[name]`` maps 't' (s since the first sim step: the header stamp, or for the
    unstamped Float64MultiArray topics the recorder's sim clock at receipt, minus sim_node's
    ``start_time``) and the :data:`COLUMNS` of
    that topic to arrays. ``t`` and ``lateral/longitudinal/heading/progress`` are the ground
    truth's samples and their errors; ``metrics`` is :func:`metrics.tracking_metrics` of them.
    """

    path_name: str
    path: Path
    topics: dict[str, dict[str, np.ndarray]]
    t: np.ndarray
    lateral: np.ndarray
    longitudinal: np.ndarray
    heading: np.ndarray
    progress: np.ndarray
    metrics: dict
    done: bool
    diverged: bool
    timed_out: bool
    sim_time: float
    wall_time: float
    steps: int
    lockstep_timeouts: int
    zero_input_steps: int
    can: dict | None = None        # CAN mode: bridge counters and the simulated board's

    def __getitem__(self, key: str):
        if key in self.topics:
            return self.topics[key]
        return getattr(self, key)

    def on_truth_time(self, topic: str, column: str) -> np.ndarray:
        """``topics[topic][column]`` held (zero-order) onto the ground truth's times ``t``
        (before a topic's first sample: its first value)."""
        series = self.topics[topic]
        if len(series["t"]) == 0:
            return np.full(len(self.t), np.nan)
        k = np.searchsorted(series["t"], self.t + 1e-9, side="right") - 1
        return np.asarray(series[column])[np.clip(k, 0, None)]


class _Recorder:
    """A node that subscribes to what the three nodes publish and decides when the run ends."""

    def __init__(self, context, cfg: SilConfig, sim_config, guidance: GuidanceParams,
                 can: bool = False):
        from geometry_msgs.msg import TwistStamped
        from nav_msgs.msg import Odometry
        from rclpy.node import Node
        from rclpy.parameter import Parameter
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray

        from crawler_sm_adrc.nodes import common as C

        self.C = C
        from rclpy.event_handler import SubscriptionEventCallbacks

        # Lean: no parameter services, no rosout, no QoS-event handlers (each entity joins
        # every wait of the executor, and this node is pure overhead on the loop).
        self.node = Node("sil_recorder", context=context, start_parameter_services=False,
                         enable_rosout=False,
                         parameter_overrides=[Parameter("use_sim_time", value=True)])
        quiet = SubscriptionEventCallbacks(use_default_callbacks=False)
        self.columns = {**COLUMNS, **(CAN_COLUMNS if can else {})}
        self.rows: dict[str, list] = {k: [] for k in self.columns}
        self.cfg, self.sim_config = cfg, sim_config
        self.truth = Guidance(cfg.path, guidance)
        self._t_prev = self._t_first = None
        self.done_at = None
        self.finished = self.diverged = False
        qos = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
        def sub(msg_type, topic, callback, q):
            self.node.create_subscription(msg_type, topic, callback, q, event_callbacks=quiet)

        sub(Odometry, "odom", lambda m: self._odom("odom", m), qos)
        sub(Odometry, "ground_truth", self._truth, qos)
        sub(TwistStamped, "cmd_vel", self._cmd_vel, qos)
        sub(Float64MultiArray, "track_cmd", lambda m: self._array("track_cmd", m), qos)
        sub(Float64MultiArray, "guidance/tracking_error", lambda m: self._array("tracking_error", m), qos)
        sub(Float64MultiArray, "controller/disturbance", lambda m: self._array("disturbance", m), qos)
        sub(JointState, "joint_states", self._joints, qos)
        sub(Odometry, "wheel_odom", lambda m: self._odom("wheel_odom", m), qos)
        self.topic_of = {"odom": "odom", "ground_truth": "ground_truth", "cmd_vel": "cmd_vel",
                         "track_cmd": "track_cmd", "tracking_error": "guidance/tracking_error",
                         "disturbance": "controller/disturbance", "joint_states": "joint_states",
                         "wheel_odom": "wheel_odom"}
        if can:
            sub(Float64MultiArray, CAN_SIM_REMAPS["track_cmd"], lambda m: self._array("motor_input", m), qos)
            sub(Odometry, CAN_SIM_REMAPS["wheel_odom"], lambda m: self._odom("sim_wheel_odom", m), qos)
            self.topic_of.update(motor_input=CAN_SIM_REMAPS["track_cmd"],
                                 sim_wheel_odom=CAN_SIM_REMAPS["wheel_odom"])

    @staticmethod
    def _t(stamp) -> float:
        return stamp.sec + stamp.nanosec * 1e-9

    def _odom(self, key, msg) -> tuple:
        row = (self._t(msg.header.stamp),) + tuple(I.odom_state(msg))
        self.rows[key].append(row)
        return row

    def _truth(self, msg) -> None:
        t, x, y, theta, v, _ = self._odom("ground_truth", msg)
        if self.finished:
            return
        if self._t_first is None:
            self._t_first = t
        dt = 0.0 if self._t_prev is None else t - self._t_prev
        self._t_prev = t
        e = self.truth.step(x, y, theta, v, max(dt, 0.0))
        c = self.sim_config
        # The end of a run, as core/simulate.py decides it.
        if not math.isfinite(e.lateral) or abs(e.lateral) > c.diverge_distance:
            self.diverged = self.finished = True
        elif e.done and self.done_at is None:
            self.done_at = t
        if self.done_at is not None and (abs(v) < c.stop_speed or t - self.done_at >= c.settle_time):
            self.finished = True
        if t - self._t_first >= c.t_max:
            self.finished = True

    def _cmd_vel(self, msg) -> None:
        self.rows["cmd_vel"].append((self._t(msg.header.stamp), msg.twist.linear.x, msg.twist.angular.z))

    def _array(self, key, msg) -> None:
        now = self.node.get_clock().now().nanoseconds * 1e-9
        self.rows[key].append((now, *msg.data))

    def _joints(self, msg) -> None:
        self.rows["joint_states"].append((self._t(msg.header.stamp), *msg.velocity, *msg.effort))

    def matched(self) -> bool:
        return all(self.node.count_publishers(t) > 0
                   for t in self.topic_of.values())

    def arrays(self, origin: float = 0.0) -> dict[str, dict[str, np.ndarray]]:
        """Columns per topic, times in s since ``origin`` (the sim's first step)."""
        out = {}
        for key, cols in self.columns.items():
            width = 1 + len(cols)
            rows = [r for r in self.rows[key] if len(r) == width]
            a = np.asarray(rows, dtype=float).reshape(-1, width)
            order = np.argsort(a[:, 0], kind="stable")
            a = a[order]
            out[key] = {"t": a[:, 0] - origin, **{c: a[:, i + 1] for i, c in enumerate(cols)}}
        return out


EXECUTORS = ("events", "single", "multi")


def make_executor(kind: str, context):
    """See :func:`crawler_sm_adrc.tools.bringup.make_executor`."""
    from crawler_sm_adrc.tools.bringup import make_executor as make

    return make(kind, context=context)


def _overrides(values: Mapping[str, Any]):
    from rclpy.parameter import Parameter
    return [Parameter(k, value=v) for k, v in values.items()]


def run_sil(path: str | os.PathLike = "u", params_file: str | os.PathLike | None = None,
            gains_file: str | os.PathLike | None = None, seed: int | None = None,
            timeout: float = 120.0, *, terrain: str | None = None, sim_config=None,
            node_overrides: Mapping[str, Mapping[str, Any]] | None = None,
            executor: str = "events", instrument=None, can: bool = False) -> SilResult:
    """One trial through the real nodes over DDS: path 'u', 'v' or a waypoint file.

    ``params_file``: the nodes' YAML (default: the package's config/params.yaml);
    ``gains_file``: the controller's gains (default: the file's ``gains_file``); ``seed``: the
    terrain and sensor seeds (default: the file's); ``terrain``: a terrain preset;
    ``sim_config``: a core ``simulate.SimConfig`` (start offset, end and divergence rules);
    ``node_overrides``: {node name: {parameter: value}} applied last; ``timeout``: wall seconds;
    ``executor``: one of :data:`EXECUTORS`; ``instrument``: called with {'sim', 'guidance',
    'controller', 'recorder': node} once they exist, before the run starts (benchmarks wrap
    their callbacks there; 'can_bridge' too in CAN mode); ``can``: commands go through
    can_bridge_node, a virtual CAN bus and the simulated M8 board (module docstring), with
    can_bridge_node's section of the YAML under the run's settings (virtual bus, sim_board,
    the plant's track gauge, ``tx_rate_hz`` half the control rate: below it, the bridge sends
    exactly one frame per track_cmd in lock-step, which keeps a run deterministic).
    """
    import rclpy
    from rclpy.context import Context
    from crawler_sm_adrc.core import simulate
    from crawler_sm_adrc.nodes.common import shutdown_node
    from crawler_sm_adrc.nodes.controller_node import ControllerNode
    from crawler_sm_adrc.nodes.guidance_node import GuidanceNode
    from crawler_sm_adrc.nodes.sim_node import SimNode

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if not (isinstance(timeout, (int, float)) and timeout > 0):
        raise ValueError(f"timeout must be a positive number of seconds, got {timeout!r}")
    if executor not in EXECUTORS:
        raise ValueError(f"executor must be one of {EXECUTORS}, got {executor!r}")
    cfg = load_config(path, params_file, gains_file, seed, terrain)
    sc = sim_config if sim_config is not None else simulate.SimConfig()
    x0, y0, th0 = start_pose(cfg.path, sc)
    sim_params = {"publish_clock": True, "lockstep": True, "real_time_factor": 0.0,
                  "dt": 1.0 / cfg.rate_hz, "initial_x": x0, "initial_y": y0, "initial_theta": th0,
                  "initial_speed": float(sc.initial_speed),
                  "output_mode": str(cfg.controller.get("output_mode", "voltage"))}
    for k in ("terrain_seed", "sensor_seed", "terrain"):
        if k in cfg.sim:
            sim_params[k] = cfg.sim[k]
    per_node = {
        "sim_node": {**cfg.sections["sim_node"], "use_sim_time": True, **sim_params},
        "guidance_node": {**cfg.sections["guidance_node"], "use_sim_time": True,
                          "path_file": str(cfg.path_file)},
        # Steps on the tick, not on odom: stepping on odom races guidance's cmd_vel of the same
        # tick, and a lock-step run must repeat exactly (node_overrides can turn it back on).
        "controller_node": {**cfg.sections["controller_node"], "use_sim_time": True,
                            "sync_to_odom": False,
                            **({"gains_file": str(cfg.gains_file)} if cfg.gains_file else {})},
    }
    if can:
        per_node["can_bridge_node"] = {
            **cfg.sections["can_bridge_node"], "use_sim_time": True, "interface": "virtual", "channel": f"sil-{os.getpid()}-{uuid.uuid4().hex}",
            "bitrate": 0, "sim_board": True, "send_on_track_cmd": True, "can_log_file": "",
            "output_mode": sim_params["output_mode"], "tx_rate_hz": 0.5 * cfg.rate_hz}
    for node, values in (node_overrides or {}).items():
        if node not in per_node:
            raise ValueError(f"node_overrides: unknown node '{node}' (use {sorted(per_node)})")
        per_node[node].update(values)

    ns = f"/sil_{os.getpid()}_{next(_RUN_IDS)}"
    context = Context()
    rclpy.init(context=context, args=["crawler_sil", "--ros-args", "--params-file", str(cfg.params_file),
                                      "-r", f"__ns:={ns}", "-r", f"/clock:={ns}/clock",
                                      "-r", f"/diagnostics:={ns}/diagnostics"])
    executor_kind, executor = executor, None
    nodes, recorder = [], None
    wall0 = time.monotonic()
    try:
        remaps = [a for k, v in CAN_SIM_REMAPS.items() for a in ("-r", f"{k}:={v}")] if can else []
        sim = SimNode(context=context, autostart=False, cli_args=["--ros-args", *remaps] if can else None,
                      parameter_overrides=_overrides(per_node["sim_node"]))
        nodes.append(sim)
        nodes.append(GuidanceNode(context=context, parameter_overrides=_overrides(per_node["guidance_node"])))
        nodes.append(ControllerNode(context=context,
                                    parameter_overrides=_overrides(per_node["controller_node"])))
        bridge = None
        if can:
            from crawler_sm_adrc.nodes.can_bridge_node import CanBridgeNode

            bridge_params = {"track_gauge": float(sim.plant_params.b), **per_node["can_bridge_node"]}
            bridge = CanBridgeNode(context=context, parameter_overrides=_overrides(bridge_params))
            bridge.core.reset_odometry(x0, y0, th0)   # wheel_odom starts where the robot does
            nodes.append(bridge)
        recorder = _Recorder(context, cfg, sc, cfg.guidance, can=can)
        executor = make_executor(executor_kind, context)
        for n in nodes:                       # sim, guidance, controller: guidance's timer first
            executor.add_node(n)
        executor.add_node(recorder.node)
        if instrument is not None:
            instrument({"sim": nodes[0], "guidance": nodes[1], "controller": nodes[2],
                        "recorder": recorder.node, **({"can_bridge": bridge} if can else {})})
        deadline = wall0 + timeout

        def connected() -> bool:
            # Every subscriber of the run has found its publisher, both ways.
            ok = (recorder.matched() and sim.count_subscribers("odom") >= 3
                  and sim.count_subscribers(f"{ns}/clock") >= (4 if can else 3)
                  and nodes[1].count_subscribers("cmd_vel") >= 2
                  and sim.count_publishers("track_cmd") >= 1)
            if can:   # track_cmd reaches the bridge, the board reaches sim_node and back, bus open
                ok = ok and (nodes[2].count_subscribers("track_cmd") >= 2
                             and sim.count_publishers(CAN_SIM_REMAPS["track_cmd"]) >= 1
                             and sim.count_subscribers(CAN_SIM_REMAPS["track_cmd"]) >= 2
                             and sim.count_subscribers(CAN_SIM_REMAPS["joint_states"]) >= 1
                             and bridge.supervisor.state == "connected")
            return ok

        while not connected():
            if time.monotonic() > deadline:
                raise TimeoutError(f"SIL nodes did not discover each other within {timeout:g} s")
            executor.spin_once(timeout_sec=0.01)
        sim.start()
        timed_out = False
        while not recorder.finished:
            if time.monotonic() > deadline:
                timed_out = True
                break
            executor.spin_once(timeout_sec=0.05)
        sim.stop()
        for _ in range(20):                   # let the last published samples arrive
            executor.spin_once(timeout_sec=0.005)
        wall = time.monotonic() - wall0
        topics = recorder.arrays(origin=sim.p.start_time)
        steps, timeouts, zero_steps = sim.steps, sim.lockstep_timeouts, sim.zero_input_steps
        done, diverged = bool(recorder.done_at is not None and recorder.finished
                              and not recorder.diverged), recorder.diverged
        can_stats = None
        if can:
            c = bridge.core.counters
            can_stats = dict(tx=c.tx, tx_failed=c.tx_failed, rx=c.rx, dropped=c.dropped_total(),
                             unknown=c.unknown, cmd_clamped=c.cmd_clamped,
                             clamped_to_dbc=bridge.core.codec.clamped, bus_faults=c.bus_faults,
                             board=bridge.board.summary(), channel=bridge.p.channel)
    finally:
        if executor is not None:
            for n in reversed(nodes):
                executor.remove_node(n)
        for n in reversed(nodes):
            shutdown_node(n)                  # controller first: its final zero command
        if recorder is not None:
            if executor is not None:
                executor.remove_node(recorder.node)
            recorder.node.destroy_node()
        if executor is not None:
            executor.shutdown()
        context.try_shutdown()

    gt = topics["ground_truth"]
    if len(gt["t"]) < 2:
        raise RuntimeError("SIL run recorded fewer than 2 ground_truth samples")
    lat, lon, hdg, prog = metrics.errors_along_path(cfg.path, gt["t"], gt["x"], gt["y"], gt["theta"],
                                                    params=cfg.guidance)
    m = metrics.tracking_metrics(gt["t"], lat, lon, hdg)
    return SilResult(path_name=str(path), path=cfg.path, topics=topics, t=gt["t"], lateral=lat,
                     longitudinal=lon, heading=hdg, progress=prog, metrics=m, done=done,
                     diverged=diverged, timed_out=timed_out, sim_time=float(gt["t"][-1]),
                     wall_time=wall, steps=steps, lockstep_timeouts=timeouts,
                     zero_input_steps=zero_steps, can=can_stats)


def run_core(path: str | os.PathLike = "u", params_file: str | os.PathLike | None = None,
             gains_file: str | os.PathLike | None = None, seed: int | None = None, *,
             terrain: str | None = None, sim_config=None):
    """The same trial through core/simulate.py alone (no ROS): the SIL run's reference.

    Same YAML, path file, presets, seeds, gains, guidance parameters and control period.
    """
    from crawler_sm_adrc.core import simulate
    from crawler_sm_adrc.core.smadrc import ControllerConfig
    from crawler_sm_adrc.core.gainfile import load_gains_file
    from crawler_sm_adrc.nodes.sim_node import SimNodeParams

    cfg = load_config(path, params_file, gains_file, seed, terrain)
    s = P.validate(SimNodeParams, _pick(SimNodeParams, cfg.sim), where=f"{cfg.params_file}: sim_node")
    controller = P.validate(ControllerConfig, {**_pick(ControllerConfig, cfg.controller),
                                               "dt": 1.0 / cfg.rate_hz},
                            where=f"{cfg.params_file}: controller_node")
    linear, angular = load_gains_file(cfg.gains_file) if cfg.gains_file else (None, None)
    scenario = simulate.make_scenario(cfg.path, plant=s.plant, terrain=s.terrain, sensors=s.sensors,
                                      guidance=cfg.guidance, controller=controller,
                                      sim=sim_config)
    return simulate.run(scenario, linear, angular, terrain_seed=s.terrain_seed,
                        sensor_seed=s.sensor_seed)


def run_demo_trial(path_name: str, *, gains_file=None, seed: int | None = None,
                   terrain: str | None = None, params_file=None, timeout: float = 120.0,
                   sim_config=None, can: bool = False) -> dict:
    """One SIL trial in the form crawler_demo plots: series on the ground truth's time base.

    ``can``: the commands go through can_bridge_node, a python-can virtual bus and the
    simulated M8 board (the whole chain), as :func:`run_sil`'s CAN mode."""
    r = run_sil(path_name, params_file=params_file, gains_file=gains_file, seed=seed,
                timeout=timeout, terrain=terrain, sim_config=sim_config, can=can)
    gt = r.topics["ground_truth"]
    hold = r.on_truth_time
    return dict(t=r.t, x=gt["x"], y=gt["y"], lateral=r.lateral, longitudinal=r.longitudinal,
                heading=r.heading, v_left=hold("joint_states", "v_left"),
                v_right=hold("joint_states", "v_right"), u_left=hold("track_cmd", "left"),
                u_right=hold("track_cmd", "right"), z3_v=hold("disturbance", "linear"),
                z3_w=hold("disturbance", "angular"), metrics=r.metrics, done=r.done, path=r.path,
                wall_time=r.wall_time, lockstep_timeouts=r.lockstep_timeouts)
