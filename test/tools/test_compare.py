"""crawler_compare: a --quick run end to end, its table and files; the table helpers."""

import numpy as np
import pytest

from crawler_sm_adrc.core import metrics
from crawler_sm_adrc.core.gainfile import load_gains_file
from crawler_sm_adrc.tools import compare
from crawler_sm_adrc.tuning import comparison


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("compare")
    rc = compare.main(["--quick", "--paths", "u", "v", "--workers", "1", "--out", str(out)])
    return rc, out


def test_quick_comparison_writes_gains_table_and_figures(quick_run, capsys):
    rc, out = quick_run
    assert rc == 0
    for path in ("u", "v"):
        for method in ("psma", "spsma"):
            f = out / "gains" / f"{path}_{method}_sim.yaml"   # --quick never touches config/gains
            load_gains_file(f)
            text = f.read_text()
            assert f"algorithm: {'pso' if method == 'psma' else 'spso'}" in text and "best of 2" in text
        for fig in ("fitness", "trajectory", "errors"):
            assert (out / f"{path}_{fig}.png").stat().st_size > 1000
        table = (out / f"{path}_table.md").read_text()
        for row in ("| SMA |", "| PSMA |", "| SPSMA |", "| paper PSMA |", "| SPSMA vs SMA |", "| SPSMA vs PSMA |"):
            assert row in table, row
        assert " ± " in table and "after first convergence" in table
        number = {"u": 4, "v": 6}[path]     # the paper's own numbers beside the comparison
        assert f"the paper's own Table {number}" in table and f"| paper SPSMA (Table {number}) |" in table
        csv_text = (out / f"{path}_metrics.csv").read_text()
        assert csv_text.count("seed 101") == 2 * 5 and "seed 102" in csv_text   # 5 sets x 2 sections
    summary = (out / "summary.md").read_text()
    assert "## U path" in summary and "## V path" in summary and "held-out terrain seeds 101..102" in summary


def test_tuned_sets_differ_from_the_start(quick_run):
    _, out = quick_run
    from crawler_sm_adrc.core.resources import config_path

    start = load_gains_file(config_path("gains", "u_sma.yaml"))
    assert load_gains_file(out / "gains" / "u_spsma_sim.yaml") != start


def test_held_out_seeds_must_not_be_tuning_seeds(tmp_path, capsys):
    rc = compare.main(["--quick", "--terrain-seeds", "101", "--out", str(tmp_path)])
    assert rc == 2
    assert "held-out seeds [101] are also tuning seeds" in capsys.readouterr().err
    assert not (tmp_path / "gains").exists()


def test_default_gains_dir_is_under_out_never_the_shipped_config(tmp_path, capsys, monkeypatch):
    from crawler_sm_adrc.core.resources import config_path

    shipped = {f: f.read_bytes() for f in config_path("gains").glob("*.yaml")}
    args = compare.build_parser().parse_args(["--out", str(tmp_path)])
    assert args.gains_dir is None and "<out>/gains" in compare.build_parser().format_help()
    # a second run into the same --out keeps the first one's files without --force
    (tmp_path / "summary.md").write_text("earlier\n")
    assert compare.main(["--quick", "--paths", "u", "--workers", "1", "--out", str(tmp_path)]) == 2
    assert "exists: not overwritten (give --force" in capsys.readouterr().err
    assert (tmp_path / "summary.md").read_text() == "earlier\n"
    assert {f: f.read_bytes() for f in config_path("gains").glob("*.yaml")} == shipped


def test_existing_gain_file_is_kept_without_force(tmp_path, capsys):
    (tmp_path / "g").mkdir()
    (tmp_path / "g" / "u_spsma_sim.yaml").write_text("mine\n")
    assert compare.main(["--quick", "--paths", "u", "--gains-dir", str(tmp_path / "g"), "--out", str(tmp_path)]) == 2
    assert "gain file" in capsys.readouterr().err and (tmp_path / "g" / "u_spsma_sim.yaml").read_text() == "mine\n"


def test_compare_refuses_other_paths(tmp_path, capsys):
    wp = tmp_path / "p.csv"
    wp.write_text("x,y\n0,0\n5,0\n")
    assert compare.main(["--quick", "--paths", str(wp), "--out", str(tmp_path / "o")]) == 2
    assert "compares the paper's paths" in capsys.readouterr().err


def _trial(lat, done=True):
    t = np.linspace(0.0, 10.0, 101)
    lat = np.asarray(lat, dtype=float)
    return dict(metrics=metrics.tracking_metrics(t, lat, 0.5 * lat, 0.1 * lat), done=done, diverged=False,
                tv_w=10.0)


def test_summary_improvement_and_levels_off():
    a = [_trial(np.full(101, 0.02)), _trial(np.full(101, 0.04))]
    b = [_trial(np.full(101, 0.01)), _trial(np.full(101, 0.01), done=False)]
    sa, sb = comparison.summarise(a), comparison.summarise(b)
    assert sa["max_lateral"] == pytest.approx((0.03, 0.01))
    assert sb["done"] == 1 and sa["done"] == 2
    text = comparison.improvements({"SMA": sa, "SPSMA": sb}, [("SMA", "SPSMA")])
    assert "| SPSMA vs SMA | +66.7 %" in text       # (0.03 - 0.01) / 0.03
    tab = comparison.table({"SMA": sa}, 2)
    assert "| SMA | 3.00 ± 1.00 |" in tab
    never = [_trial(np.full(101, 0.2))]
    assert comparison.summarise(never, "converged")["converged"] == 0
    assert "| C | not converged |" in comparison.table({"C": comparison.summarise(never, "converged")}, 1)


def test_trials_that_did_not_finish_are_left_out_and_marked():
    dnf = _trial(np.full(101, 9.18), done=False)             # a time-out: 918 cm
    mixed = comparison.summarise([_trial(np.full(101, 0.01)), dnf])
    assert mixed["max_lateral"] == pytest.approx((0.01, 0.0)) and mixed["done"] == 1
    none = comparison.summarise([dnf, dnf])
    tab = comparison.table({"V SPSMA": none}, 2)
    assert "| V SPSMA | did not finish |" in tab and "918" not in tab
    assert "n/a" in comparison.improvements({"SMA": mixed, "X": none}, [("SMA", "X")])
    assert comparison.levels_off(np.array([5.0, 3.0, 2.0, 2.01, 2.0])) == 3
