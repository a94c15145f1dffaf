"""A SIL run with a starved controller: controller_node skips its ticks by a pattern.

A CPU that starves the controller makes it miss periods: no step, nothing published, and the
motor board holds the last command. Here the controller's control clock declines the tick of
every ``every``-th period from ``start`` s of sim time on; in lock-step the skipped period's
held command is sent to sim_node again (what the board would apply anyway), so sim time goes
on at once and a run repeats exactly. The next step then integrates the periods that passed
(core/control_clock.py) and reports them on controller/timing, so guidance slows or stops on
them (core/degradation.py) as it would on a starved CPU.
"""

from __future__ import annotations

from crawler_sm_adrc.core import degradation as D
from crawler_sm_adrc.core import simulate
from crawler_sm_adrc.sil.run import SilResult, prepare_sil


class Watch:
    """What guidance and the controller did in a run: levels reached, lowest speed scale, the
    share of periods the controller missed (``attach`` takes a prepared trial's nodes)."""

    def __init__(self):
        self.levels: list[str] = []       # each level guidance was at, in the order first seen
        self.lowest_scale = 1.0
        self.nodes: dict = {}

    def attach(self, nodes: dict) -> None:
        self.nodes = nodes
        g = nodes["guidance"]
        degrade = g._degrade      # its timer holds the bound _step; _degrade is looked up per step

        def watched(t):
            level = degrade(t)
            if level not in self.levels:
                self.levels.append(level)
            self.lowest_scale = min(self.lowest_scale, 0.0 if level == D.STOP else g.speed_scale)
            return level

        g._degrade = watched

    @property
    def missed_share_run(self) -> float:
        """Periods missed over all periods of the run."""
        c = self.nodes["controller"].control_clock
        total = c.steps + c.missed_periods
        return c.missed_periods / total if total else 0.0


def starve(controller, every: int, start: float) -> None:
    """Make ``controller`` (a ControllerNode stepping on its ticks) skip the tick of every
    ``every``-th period from ``start`` s of its clock on (0: none), re-sending the held
    track_cmd in the period skipped."""
    if every < 0 or every == 1:
        raise ValueError(f"every must be 0 (none) or >= 2 (a step in between), got {every}")
    if every == 0:
        return
    clock = controller.control_clock
    on_tick, period = clock.on_tick, clock.period_ns
    start_ns = int(start * 1e9)

    def starved_tick(grid_ns: int, now_ns: int):
        k = now_ns // period
        if now_ns >= start_ns and k % every == 0 and clock.last_slot is not None:
            controller.republish_held_command()
            return None
        return on_tick(grid_ns, now_ns)

    clock.on_tick = starved_tick


def starved_run(path: str, every: int, start: float, *, sim_config=None,
                **run_kwargs) -> tuple[SilResult, Watch]:
    """A lock-step SIL run (:func:`~crawler_sm_adrc.sil.run.prepare_sil`) of ``path`` with the controller starved as :func:`starve`
    says (its steps on the tick: ``sync_to_odom`` false, the SIL's own setting)."""
    watch = Watch()
    overrides = dict(run_kwargs.pop("node_overrides", None) or {})
    overrides["controller_node"] = {**overrides.get("controller_node", {}), "sync_to_odom": False}
    timeout, stall = run_kwargs.pop("timeout", None), run_kwargs.pop("stall_timeout", 60.0)
    with prepare_sil(path, sim_config=sim_config or simulate.SimConfig(), node_overrides=overrides,
                     **run_kwargs) as trial:
        watch.attach(trial.nodes)
        starve(trial.nodes["controller"], every, start)
        r = trial.run(timeout, stall)
    return r, watch
