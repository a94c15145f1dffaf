"""One SIL run: the package's nodes and a recorder in one process, on lock-step sim time."""

from __future__ import annotations

import dataclasses
import itertools
import os
import time
import uuid
from typing import Any, Callable, Mapping

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter

from crawler_sm_adrc import interfaces as I
from crawler_sm_adrc.core import metrics, simulate
from crawler_sm_adrc.core.params import as_dict
from crawler_sm_adrc.core.paths import Path
from crawler_sm_adrc.nodes.can_bridge_node import CanBridgeNode
from crawler_sm_adrc.nodes.base import make_executor, shutdown_node
from crawler_sm_adrc.nodes.controller_node import ControllerNode
from crawler_sm_adrc.nodes.guidance_node import GuidanceNode
from crawler_sm_adrc.nodes.sim_node import SimNode
from crawler_sm_adrc.sil.config import SilConfig, load_config, start_pose
from crawler_sm_adrc.sil.recorder import SIM_WHEEL_ODOM, TOPICS, SilCollector

EXECUTORS = ("events", "single", "multi")
#: sim_node's remaps in CAN mode: its input comes from the board, its encoders go to the board.
CAN_SIM_REMAPS = {I.TRACK_CMD: I.BOARD_MOTOR_INPUT, I.JOINT_STATES: I.BOARD_ENCODERS,
                  I.WHEEL_ODOM: SIM_WHEEL_ODOM}
_RUN_IDS = itertools.count()


@dataclasses.dataclass
class SilResult:
    """What the nodes published during one run, as arrays, and the metrics of the true pose.

    ``topics[name]`` maps 't' (s since the first sim step: the header stamp, or for the
    unstamped Float64MultiArray topics the recorder's sim clock at receipt, minus sim_node's
    ``start_time``) and the :data:`~crawler_sm_adrc.sil.recorder.COLUMNS` of that topic to
    arrays. ``t`` and ``lateral/longitudinal/heading/progress`` are the ground truth's samples
    and their errors; ``metrics`` is :func:`metrics.tracking_metrics` of them.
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


# ---------------------------------------------------------------------------------------------
# Each node's parameters for a run

def node_parameters(cfg: SilConfig, sc: simulate.SimConfig, can: bool,
                    node_overrides: Mapping[str, Mapping[str, Any]] | None = None
                    ) -> dict[str, dict[str, Any]]:
    """{node name: parameters}: each node's section of the file, then the run's settings, then
    ``node_overrides``."""
    x0, y0, th0 = start_pose(cfg.path, sc)
    sim = {"publish_clock": True, "lockstep": True, "real_time_factor": 0.0,
           "dt": 1.0 / cfg.rate_hz, "initial_x": x0, "initial_y": y0, "initial_theta": th0,
           "initial_speed": float(sc.initial_speed),
           "output_mode": str(cfg.controller.get("output_mode", "voltage")),
           # the run's end is the library's (the core's rule, or a driver's and its tail steps)
           "end_at_goal": False}
    for k in ("terrain_seed", "sensor_seed", "terrain", "sensors"):
        if k in cfg.sim:
            sim[k] = cfg.sim[k]
    per_node = {
        "sim_node": {**cfg.sections["sim_node"], "use_sim_time": True, **sim},
        "guidance_node": {**cfg.sections["guidance_node"], "use_sim_time": True,
                          "path_file": str(cfg.path_file),
                          **{f"localisation.{k}": v for k, v in as_dict(cfg.localisation).items()}},
        # Steps on the tick, not on odom: stepping on odom races guidance's cmd_vel of the same
        # tick, and a lock-step run must repeat exactly (node_overrides can turn it back on).
        "controller_node": {**cfg.sections["controller_node"], "use_sim_time": True,
                            "sync_to_odom": False,
                            # always given: '' (the file's choice) must not fall back to the
                            # node's default file while the core reference runs its defaults
                            "gains_file": str(cfg.gains_file) if cfg.gains_file else ""},
    }
    if can:
        # A bus channel of its own per run; below half the control rate the bridge sends
        # exactly one frame per track_cmd, which keeps a lock-step run deterministic.
        per_node["can_bridge_node"] = {
            **cfg.sections["can_bridge_node"], "use_sim_time": True, "interface": "virtual",
            "channel": f"sil-{os.getpid()}-{uuid.uuid4().hex}", "bitrate": 0, "sim_board": True,
            "send_on_track_cmd": True, "can_log_file": "", "output_mode": sim["output_mode"],
            "tx_rate_hz": 0.5 * cfg.rate_hz}
    for node, values in (node_overrides or {}).items():
        if node not in per_node:
            raise ValueError(f"node_overrides: unknown node '{node}' (use {sorted(per_node)})")
        per_node[node].update(values)
    return per_node


def _overrides(values: Mapping[str, Any]) -> list[Parameter]:
    return [Parameter(k, value=v) for k, v in values.items()]


# ---------------------------------------------------------------------------------------------
# The nodes of one run, in a context and namespace of their own

@dataclasses.dataclass(frozen=True)
class Driver:
    """What commands the robot in a run instead of guidance_node: a node made in the run's
    context (``make(context)``), whether controller_node runs behind it (False: the driver
    publishes track_cmd itself), whether it publishes cmd_vel, and when it is done (``done(node)``)."""

    name: str
    make: Callable[[Context], Any]
    done: Callable[[Any], bool]
    controller: bool = True
    cmd_vel: bool = True


class SilStack:
    """The run's nodes, recorder and executor; :meth:`close` shuts them down in reverse.

    ``driver``: a :class:`Driver` in guidance_node's place (default: guidance_node, and the run
    ends by the SIL recorder's rule, core/simulate.py's). ``recorder``: ``make(context)`` of one
    more node that records the run (crawler_record's node, into a bag); the run waits until it
    has subscribed to what the nodes publish, and it is shut down first."""

    def __init__(self, cfg: SilConfig, sc: simulate.SimConfig, per_node, *, can: bool,
                 executor: str, driver: Driver | None = None,
                 recorder: Callable[[Context], Any] | None = None):
        self.cfg, self.can = cfg, can
        self.driver, self.make_recorder = driver, recorder
        self.guidance = self.controller = self.driver_node = self.bag_recorder = None
        # A namespace of its own (/clock and /diagnostics remapped into it): runs in one
        # process, or other ROS programs in the same domain, never see each other's topics.
        self.ns = f"/sil_{os.getpid()}_{next(_RUN_IDS)}"
        self.context = Context()
        rclpy.init(context=self.context, args=[
            "crawler_sil", "--ros-args", "--params-file", str(cfg.params_file),
            "-r", f"__ns:={self.ns}", "-r", f"/clock:={self.ns}/clock",
            "-r", f"/diagnostics:={self.ns}/diagnostics"])
        self.nodes: list = []
        self.bridge = self.recorder = self.executor = None
        try:
            self._start(cfg, sc, per_node, executor)
        except BaseException:
            self.close()
            raise

    def _start(self, cfg, sc, per_node, executor_kind) -> None:
        ctx = self.context
        remaps = [a for k, v in CAN_SIM_REMAPS.items() for a in ("-r", f"{k}:={v}")]
        self.sim = SimNode(context=ctx, autostart=False,
                           cli_args=["--ros-args", *remaps] if self.can else None,
                           parameter_overrides=_overrides(per_node["sim_node"]))
        self.nodes.append(self.sim)
        if self.driver is None:
            self.guidance = GuidanceNode(context=ctx,
                                         parameter_overrides=_overrides(per_node["guidance_node"]))
            self.driver_node = self.guidance
        else:
            self.driver_node = self.driver.make(ctx)
        self.nodes.append(self.driver_node)
        if self.driver is None or self.driver.controller:
            self.controller = ControllerNode(
                context=ctx, parameter_overrides=_overrides(per_node["controller_node"]))
            self.nodes.append(self.controller)
        if self.can:
            params = {"track_gauge": float(self.sim.plant_params.b), **per_node["can_bridge_node"]}
            self.bridge = CanBridgeNode(context=ctx, parameter_overrides=_overrides(params))
            self.bridge.core.reset_odometry(*start_pose(cfg.path, sc))  # wheel_odom starts there
            self.nodes.append(self.bridge)
        self.recorder = SilCollector(ctx, cfg, sc, cfg.guidance, can=self.can)
        if self.make_recorder is not None:
            self.bag_recorder = self.make_recorder(ctx)
            self.nodes.append(self.bag_recorder)       # shut down first: it closes its bag
        self.executor = make_executor(executor_kind, context=ctx)
        for n in self.nodes:                  # sim, guidance, controller: guidance's timer first
            self.executor.add_node(n)
        self.executor.add_node(self.recorder.node)

    def named_nodes(self) -> dict[str, Any]:
        return {"sim": self.sim, "guidance": self.guidance, "controller": self.controller,
                "recorder": self.recorder.node, **({"can_bridge": self.bridge} if self.can else {}),
                **({self.driver.name: self.driver_node} if self.driver else {}),
                **({"bag_recorder": self.bag_recorder} if self.bag_recorder is not None else {})}

    def _unpublished(self) -> set[str]:
        """The SIL recorder's result keys no node of this run publishes."""
        out = set()
        if self.guidance is None:
            out.add("tracking_error")
        if self.controller is None:
            out.add("disturbance")
            if not self.driver.cmd_vel:
                out.add("cmd_vel")
        return out

    def _subscribed(self, topic: str) -> int:
        """How many of the run's nodes (the SIL recorder's too) subscribe to ``topic``."""
        name = self.sim.resolve_topic_name(topic)
        nodes = [n for n in self.nodes if n is not self.sim] + [self.recorder.node]
        return sum(any(s.topic_name == name for s in n.subscriptions) for n in nodes)

    def connected(self) -> bool:
        """Every subscriber of the run has found its publisher, both ways (and the bus is open)."""
        if self.driver is not None or self.bag_recorder is not None:
            return self._connected_with_driver()
        sim = self.sim
        ok = (self.recorder.matched() and sim.count_subscribers(I.ODOM) >= 3
              and sim.count_subscribers(f"{self.ns}/clock") >= (4 if self.can else 3)
              and self.guidance.count_subscribers(I.CMD_VEL) >= 2
              and sim.count_publishers(I.TRACK_CMD) >= 1)
        if self.can:   # track_cmd reaches the bridge, the board reaches sim_node and back
            ok = ok and (self.controller.count_subscribers(I.TRACK_CMD) >= 2
                         and sim.count_publishers(I.BOARD_MOTOR_INPUT) >= 1
                         and sim.count_subscribers(I.BOARD_MOTOR_INPUT) >= 2
                         and sim.count_subscribers(I.BOARD_ENCODERS) >= 1
                         and self.bridge.supervisor.state == "connected")
        return ok

    def _connected_with_driver(self) -> bool:
        sim, unpublished = self.sim, self._unpublished()
        ok = (self.recorder.matched(unpublished) and sim.count_publishers(I.TRACK_CMD) >= 1
              and all(sim.count_subscribers(t) >= self._subscribed(t) for t in (I.ODOM, f"{self.ns}/clock")))
        if ok and self.bag_recorder is not None:    # it subscribes as it discovers publishers
            wanted = {sim.resolve_topic_name(t) for k, t in TOPICS.items()
                      if k in ("odom", "ground_truth", "track_cmd", "joint_states", "cmd_vel")
                      and k not in unpublished}
            ok = wanted <= {s.topic_name for s in self.bag_recorder.subscriptions}
        return ok

    def drive(self, deadline: float | None, tail_steps: int = 0, stall: float | None = None) -> bool:
        """Run the sim until the driver is done (guidance_node: the SIL recorder's end rule),
        then ``tail_steps`` more steps; stop and drain. False if the wall-clock ``deadline``
        came first, or ``stall`` wall seconds passed without a sim step."""
        done = (lambda: self.recorder.finished) if self.driver is None else \
            (lambda: self.driver.done(self.driver_node))
        self.sim.start()
        ok = self.spin_until(done, deadline, 0.05, stall)
        if ok and tail_steps:
            end = self.sim.steps + tail_steps
            ok = self.spin_until(lambda: self.sim.steps >= end, deadline, 0.05, stall)
        self.sim.stop()
        self.drain()
        return ok

    def spin_until(self, done: Callable[[], bool], deadline: float | None, period: float,
                   stall: float | None = None) -> bool:
        """Spin until ``done()``; False if the wall-clock ``deadline`` came first, or ``stall``
        wall seconds passed without a sim step (a hang, told apart from a slow machine)."""
        steps, stall_end = None, None
        while not done():
            now = time.monotonic()
            if deadline is not None and now > deadline:
                return False
            if stall is not None:
                if self.sim.steps != steps:
                    steps, stall_end = self.sim.steps, now + stall
                elif now > stall_end:
                    return False
            self.executor.spin_once(timeout_sec=period)
        return True

    def drain(self) -> None:
        """Let the last published samples arrive."""
        for _ in range(20):
            self.executor.spin_once(timeout_sec=0.005)

    def can_statistics(self) -> dict:
        c, bridge = self.bridge.core.counters, self.bridge
        return dict(tx=c.tx, tx_failed=c.tx_failed, rx=c.rx, dropped=c.dropped_total(),
                    unknown=c.unknown, cmd_clamped=c.cmd_clamped,
                    clamped_to_dbc=bridge.core.codec.clamped, bus_faults=c.bus_faults,
                    board=bridge.board.summary(), channel=bridge.p.channel)

    def close(self) -> None:
        if self.executor is not None:
            for n in reversed(self.nodes):
                self.executor.remove_node(n)
        for n in reversed(self.nodes):
            shutdown_node(n)                  # controller first: its final zero command
        if self.recorder is not None:
            if self.executor is not None:
                self.executor.remove_node(self.recorder.node)
            self.recorder.close()
        if self.executor is not None:
            self.executor.shutdown()
        self.context.try_shutdown()


# ---------------------------------------------------------------------------------------------
# The run

def _check_timeouts(timeout, stall_timeout) -> None:
    for name, value in (("timeout", timeout), ("stall_timeout", stall_timeout)):
        if value is not None and not (isinstance(value, (int, float)) and value > 0):
            raise ValueError(f"{name} must be a positive number of seconds or None, got {value!r}")
    if timeout is None and stall_timeout is None:
        raise ValueError("timeout and stall_timeout are both None: nothing would end a hung run")


class SilTrial:
    """A SIL trial set up by :func:`prepare_sil`: its nodes exist and nothing runs yet.

    ``nodes`` ({'sim', 'guidance', 'controller', 'recorder': node}, 'can_bridge' too in CAN
    mode) is there for a caller that watches the run (a benchmark wraps callbacks, a test
    subscribes or stops a publisher) before :meth:`run` starts it. :meth:`run` runs it once and
    closes the nodes; :meth:`close` (or ``with``) closes a trial that is not run.
    """

    def __init__(self, path_name: str, cfg: SilConfig, stack: SilStack, wall0: float):
        self.path_name, self.cfg, self._stack, self._wall0 = path_name, cfg, stack, wall0
        self.nodes = stack.named_nodes()

    def __enter__(self) -> "SilTrial":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self._stack is not None:
            stack, self._stack = self._stack, None
            stack.close()

    def run(self, timeout: float | None = 120.0, stall_timeout: float | None = None) -> SilResult:
        """Run the trial to its end: ``timeout``: wall seconds since :func:`prepare_sil` began
        (None: no limit); ``stall_timeout``: wall seconds without a sim step, or without the
        nodes discovering each other, before the run ends as timed out (None: off): the guard
        against a hang that a slow or busy machine does not trip."""
        if self._stack is None:
            raise RuntimeError("a SilTrial runs once")
        stack, wall0 = self._stack, self._wall0
        try:
            _check_timeouts(timeout, stall_timeout)
            deadline = None if timeout is None else wall0 + timeout
            found = deadline if stall_timeout is None else wall0 + stall_timeout
            if deadline is not None and found is not None:
                found = min(found, deadline)
            if not stack.spin_until(stack.connected, found, 0.01):
                raise TimeoutError(f"SIL nodes did not discover each other within {found - wall0:g} s")
            sim, recorder = stack.sim, stack.recorder
            sim.start()
            timed_out = not stack.spin_until(lambda: recorder.finished, deadline, 0.05, stall_timeout)
            sim.stop()
            stack.drain()
            wall = time.monotonic() - wall0
            topics = recorder.arrays(origin=sim.p.start_time)
            done = bool(recorder.done_at is not None and recorder.finished and not recorder.diverged)
            counts = dict(steps=sim.steps, lockstep_timeouts=sim.lockstep_timeouts,
                          zero_input_steps=sim.zero_input_steps)
            can_stats = stack.can_statistics() if stack.can else None
            diverged = recorder.diverged
        finally:
            self.close()
        return _result(self.path_name, self.cfg, topics, done=done, diverged=diverged,
                       timed_out=timed_out, wall_time=wall, can=can_stats, **counts)


def prepare_sil(path: str | os.PathLike = "u", params_file: str | os.PathLike | None = None,
                gains_file: str | os.PathLike | None = None, seed: int | None = None, *,
                terrain: str | None = None, sensors: str | None = None, sim_config=None,
                node_overrides: Mapping[str, Mapping[str, Any]] | None = None,
                executor: str = "events", can: bool = False) -> SilTrial:
    """The nodes of one trial, started and not yet run (:class:`SilTrial`); the arguments are
    :func:`run_sil`'s. The wall time of the run counts from here."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if executor not in EXECUTORS:
        raise ValueError(f"executor must be one of {EXECUTORS}, got {executor!r}")
    cfg = load_config(path, params_file, gains_file, seed, terrain, sensors)
    sc = sim_config if sim_config is not None else simulate.SimConfig()
    per_node = node_parameters(cfg, sc, can, node_overrides)
    wall0 = time.monotonic()
    return SilTrial(str(path), cfg, SilStack(cfg, sc, per_node, can=can, executor=executor), wall0)


def run_sil(path: str | os.PathLike = "u", params_file: str | os.PathLike | None = None,
            gains_file: str | os.PathLike | None = None, seed: int | None = None,
            timeout: float | None = 120.0, *, terrain: str | None = None, sensors: str | None = None,
            sim_config=None, node_overrides: Mapping[str, Mapping[str, Any]] | None = None,
            executor: str = "events", can: bool = False,
            stall_timeout: float | None = None) -> SilResult:
    """One trial through the real nodes over DDS: path 'u', 'v' or a waypoint file.

    ``params_file``: the nodes' YAML (default: the package's config/params.yaml);
    ``gains_file``: the controller's gains (default: the file's ``gains_file``); ``seed``: the
    terrain and sensor seeds (default: the file's); ``terrain``, ``sensors``: sim_node's presets
    (guidance_node's localisation follows the sensors: :func:`~crawler_sm_adrc.sil.config.load_config`);
    ``sim_config``: a core ``simulate.SimConfig`` (start offset, end and divergence rules);
    ``node_overrides``: {node name: {parameter: value}} applied last; ``timeout``: wall seconds
    for the whole run (None: no limit); ``stall_timeout``: wall seconds without a sim step, or
    without the nodes discovering each other, before the run ends as timed out (None: off): the
    guard against a hang that a slow or busy machine does not trip;
    ``executor``: one of :data:`EXECUTORS`; ``can``: commands go through
    can_bridge_node, a virtual CAN bus and the simulated M8 board (the package docstring), with
    can_bridge_node's section of the YAML under the run's settings (virtual bus, sim_board,
    the plant's track gauge, ``tx_rate_hz`` half the control rate: below it, the bridge sends
    exactly one frame per track_cmd in lock-step, which keeps a run deterministic).
    A caller that watches the nodes while they run uses :func:`prepare_sil` and
    :meth:`SilTrial.run` instead.
    """
    _check_timeouts(timeout, stall_timeout)
    trial = prepare_sil(path, params_file, gains_file, seed, terrain=terrain, sensors=sensors,
                        sim_config=sim_config, node_overrides=node_overrides, executor=executor,
                        can=can)
    return trial.run(timeout, stall_timeout)


def _result(path_name: str, cfg: SilConfig, topics, **run) -> SilResult:
    """The run's arrays with the paper's metrics of the true pose (the core's own functions)."""
    gt = topics["ground_truth"]
    if len(gt["t"]) < 2:
        raise RuntimeError("SIL run recorded fewer than 2 ground_truth samples")
    lat, lon, hdg, prog = metrics.errors_along_path(cfg.path, gt["t"], gt["x"], gt["y"], gt["theta"],
                                                    params=cfg.guidance)
    m = metrics.tracking_metrics(gt["t"], lat, lon, hdg)
    return SilResult(path_name=path_name, path=cfg.path, topics=topics, t=gt["t"], lateral=lat,
                     longitudinal=lon, heading=hdg, progress=prog, metrics=m,
                     sim_time=float(gt["t"][-1]), **run)


def run_demo_trial(path_name: str, *, gains_file=None, seed: int | None = None,
                   terrain: str | None = None, params_file=None, timeout: float | None = None,
                   stall_timeout: float | None = 60.0, sim_config=None, can: bool = False) -> dict:
    """One SIL trial in the form crawler_demo plots: series on the ground truth's time base
    (the keys of :func:`~crawler_sm_adrc.sil.reference.core_trial`).

    ``can``: the commands go through can_bridge_node, a python-can virtual bus and the
    simulated M8 board (the whole chain), as :func:`run_sil`'s CAN mode. A trial may take as
    long as the machine needs (``timeout`` None); it ends as timed out only after
    ``stall_timeout`` wall seconds without a sim step."""
    r = run_sil(path_name, params_file=params_file, gains_file=gains_file, seed=seed,
                timeout=timeout, stall_timeout=stall_timeout, terrain=terrain,
                sim_config=sim_config, can=can)
    gt = r.topics["ground_truth"]
    hold = r.on_truth_time
    return dict(t=r.t, x=gt["x"], y=gt["y"], lateral=r.lateral, longitudinal=r.longitudinal,
                heading=r.heading, v_left=hold("joint_states", "v_left"),
                v_right=hold("joint_states", "v_right"), u_left=hold("track_cmd", "left"),
                u_right=hold("track_cmd", "right"), z3_v=hold("disturbance", "linear"),
                z3_w=hold("disturbance", "angular"), metrics=r.metrics, done=r.done, path=r.path,
                wall_time=r.wall_time, lockstep_timeouts=r.lockstep_timeouts)
