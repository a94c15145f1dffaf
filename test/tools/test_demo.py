"""crawler_demo, the main job: tables in the paper's form and the figures, both backends."""

from __future__ import annotations

import pytest

from crawler_sm_adrc.tools import demo


def test_gain_sets_in_the_papers_order():
    sets = demo.gain_sets("u")
    assert list(sets)[:3] == ["SMA", "PSMA", "SPSMA"]
    assert all(f.is_file() for f in sets.values())


@pytest.mark.parametrize("backend", ["core", "nodes"])
def test_demo_prints_the_table_and_writes_the_figures(tmp_path, capsys, backend):
    rc = demo.main(["--backend", backend, "--paths", "u", "--gains", "sma", "--out", str(tmp_path)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "[U SMA] reached the end" in out
    assert "| Controller | Max lateral (cm) |" in out and "after first convergence" in out
    for name in ("trajectory", "errors", "tracks", "disturbance"):
        png = tmp_path / f"u_{name}.png"
        assert png.stat().st_size > 10_000, png
    assert (tmp_path / "u_metrics.csv").read_text().count("\n") >= 2


def test_unknown_gain_set_is_a_clear_error(tmp_path, capsys):
    assert demo.main(["--backend", "core", "--paths", "u", "--gains", "nosuch", "--out", str(tmp_path)]) == 2
    assert "no gain files" in capsys.readouterr().err


def test_demo_through_the_can_chain(tmp_path, capsys):
    rc = demo.main(["--can", "--paths", "u", "--gains", "sma", "--out", str(tmp_path)])
    assert rc == 0
    assert "[U SMA] reached the end" in capsys.readouterr().out


def test_can_needs_the_nodes_backend(tmp_path):
    with pytest.raises(SystemExit):
        demo.main(["--can", "--backend", "core", "--out", str(tmp_path)])
