"""Identification on the bags' own timing: stamped commands, the recorded control rate, missed
periods, bags joined at one rate, and every caveat on the console (synthetic bags, no ROS)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from synthbag import write_bag
from crawler_sm_adrc.core.plant import PlantParams
from crawler_sm_adrc.identify import IdentifyError
from crawler_sm_adrc.identify.data import join_periods, load_series, read_run, run_period
from crawler_sm_adrc.identify.excitation import ExcitationParams
from crawler_sm_adrc.identify.synthetic import open_loop_run
from crawler_sm_adrc.tools import identify as cli

DT = 0.01
RATE = {"/controller_node": {"rate_hz": 100.0, "output_mode": "voltage"}}


@pytest.fixture(scope="module")
def run():
    short = ExcitationParams(mode="voltage", step_time=1.0, chirp_time=4.0, prbs_time=6.0)
    return open_loop_run(PlantParams(), short, seed=2)


def wall_clock(t):
    """A recorder on wall time against a sim at 2x real time: half the rate, another epoch, and
    receive times that wander by up to 0.8 of a sim period."""
    return 1.7e9 + 0.5 * t + 0.004 * math.sin(37.0 * t)


def acting(run, s, sent=None):
    """The command each period of ``s`` should hold: the last one computed at or before it."""
    idx = np.arange(len(run["t"])) if sent is None else np.flatnonzero(sent)
    k = idx[np.searchsorted(run["t"][idx] + 50.0, s.t + 1e-9, side="right") - 1]
    return run["u_left"][k]


def test_stamped_commands_are_timed_by_their_stamps_whatever_clock_the_recorder_ran_on(tmp_path, run):
    lag = DT * (0.2 + 0.6 * (np.arange(len(run["t"])) % 7) / 7)
    bag = write_bag(tmp_path / "stamped", run, cmd_lag=lag, stamped=True, received=wall_clock, parameters=RATE)
    s = load_series(bag)
    assert s.dt == DT
    np.testing.assert_array_equal(s.u_left, acting(run, s))      # every period its own command
    assert any("timed by their stamps" in n for n in s.notes) and not s.caveats
    # the same bag without the stamped topic: receive times, on another clock, said
    old = load_series(write_bag(tmp_path / "plain", run, cmd_lag=lag, received=wall_clock, parameters=RATE))
    assert any("recorded on another clock than the robot's" in c and "0.5x" in c for c in old.caveats)
    assert any("no track_cmd_stamped" in c for c in old.caveats)


def test_stamps_on_another_clock_than_the_odometry_are_refused(tmp_path, run):
    bag = write_bag(tmp_path / "mixed", run, stamped=True, plain=False, stamp_clock=lambda t: t + 1.7e9)
    with pytest.raises(IdentifyError, match="different clocks"):
        load_series(bag)


def test_the_period_is_the_recorded_rate_else_the_flag_else_an_estimate_said_so(tmp_path, run):
    lag = DT * np.random.default_rng(1).uniform(0.05, 0.95, len(run["t"]))
    recorded = read_run(write_bag(tmp_path / "rate", run, cmd_lag=lag, parameters=RATE))
    p = run_period(recorded)
    assert (p.dt, p.estimated) == (DT, False) and "/controller_node rate_hz 100" in p.source
    bare = read_run(write_bag(tmp_path / "bare", run, cmd_lag=lag))
    assert run_period(bare).estimated and run_period(bare, 0.01) == run_period(bare, 0.01)
    assert run_period(bare, 0.01).source == "--control-period"
    assert any("estimated from the command intervals" in c for c in load_series(tmp_path / "bare").caveats)
    # excite_node in voltage mode sends track_cmd: its rate, not the controller's
    both = {"/excite_node": {"rate_hz": 50.0, "mode": "voltage"}, **RATE}
    assert run_period(read_run(write_bag(tmp_path / "excite", run, parameters=both))).dt == 0.02


def test_missed_periods_hold_the_last_command_and_are_counted(tmp_path, run):
    sent = np.random.default_rng(4).random(len(run["t"])) > 0.2
    sent[0] = True
    s = load_series(write_bag(tmp_path / "missed", run, stamped=True, sent=sent, parameters=RATE))
    np.testing.assert_array_equal(s.u_left, acting(run, s, sent))
    k0 = int(round((s.t[0] - 50.0) / DT))
    missed = int((~sent[k0:k0 + len(s)]).sum())
    assert any(f"{missed} of {len(s)} periods had no command of their own" in n for n in s.notes)


def test_bags_of_one_rate_join_whatever_their_jitter_and_other_rates_are_refused(tmp_path, run):
    half = len(run["t"]) // 2
    a = write_bag(tmp_path / "a", {k: v[:half] for k, v in run.items()}, stamped=True, parameters=RATE)
    # a loaded machine: every other period missed, so the intervals alone read 0.02 s
    sent = np.arange(len(run["t"]) - half) % 2 == 0
    b = write_bag(tmp_path / "b", {k: v[half:] for k, v in run.items()}, t0=500.0, stamped=True,
                  sent=sent, parameters=RATE)
    runs = [read_run(a), read_run(b)]
    assert [p.dt for p in join_periods(runs)] == [DT, DT]
    other = write_bag(tmp_path / "c", {k: v[half:] for k, v in run.items()}, t0=900.0, stamped=True,
                      parameters={"/controller_node": {"rate_hz": 50.0}})
    with pytest.raises(IdentifyError, match="different control periods"):
        join_periods([runs[0], read_run(other)])


def test_every_caveat_of_the_report_reaches_the_console(tmp_path, run, capsys):
    bag = write_bag(tmp_path / "old", run)           # no stamps, no recorded rate
    out = tmp_path / "robot.yaml"
    assert cli.main([str(bag), "--out", str(out), "--terrain", "flat", "--hold-out", "1"]) == 0
    err = capsys.readouterr().err
    caveats = [line for line in err.splitlines() if line.startswith("crawler_identify: caveat: ")]
    assert any("estimated from the command intervals" in c for c in caveats)
    assert any("no track_cmd_stamped" in c for c in caveats)
    assert any("the held-out fit is the training fit" in c for c in caveats)
    report = (tmp_path / "robot_report" / "identify.md").read_text()
    for c in caveats:
        assert c.removeprefix("crawler_identify: caveat: ") in report
