"""The paper's printed Tables 4 and 6 (trials/paper.py): their rows, the (sic) marks, and the
Markdown they are appended to."""

import math

import pytest

from crawler_sm_adrc.core import metrics
from crawler_sm_adrc.trials import paper

KEYS = [k for k, _, _ in metrics.TABLE_COLUMNS]


def test_paper_tables_as_printed():
    assert paper.table_number("u") == 4 and paper.table_number("v") == 6
    v = dict(paper.rows("v"))
    assert v["paper PSMA (Table 6)"][5] == "1.47 (sic)" and v["paper SPSMA (Table 6)"][0] == "6.16"
    assert [n for n, _ in paper.rows("u")] == [f"paper {k} (Table 4)" for k in ("SMA", "PSMA", "SPSMA")]
    with pytest.raises(ValueError, match="only u, v"):
        paper.table_number("w")


@pytest.mark.parametrize("path_name", sorted(paper.TABLES))
def test_every_row_has_one_cell_per_column_two_decimals_and_sic_only_where_marked(path_name):
    rows = paper.rows(path_name)
    assert len(rows) == len(paper.ORDER) == 3
    for (name, cells), controller in zip(rows, paper.ORDER):
        assert controller in name and len(cells) == len(KEYS)
        for key, cell, value in zip(KEYS, cells, paper.TABLES[path_name][1][controller]):
            marked = (path_name, controller, key) in paper.SIC
            assert cell == f"{value:.2f}" + (" (sic)" if marked else "")


def test_each_sic_cell_contradicts_the_geometry():
    """A mean position error is at least the mean lateral error (its component); a yaw error
    (rad, wrapped) is at most pi."""
    for path_name, controller, key in paper.SIC:
        row = dict(zip(KEYS, paper.TABLES[path_name][1][controller]))
        if key == "mean_position":
            assert row["mean_position"] < row["mean_lateral"]
        else:
            assert key == "max_yaw" and row["max_yaw"] > math.pi


def test_beside_appends_the_papers_rows_to_the_packages_table():
    stats = {k: 0.01 for k in KEYS}
    table = metrics.format_table([("SMA", stats)])
    out = paper.beside(table, "v")
    lines = out.splitlines()
    assert out.startswith(table) and out.endswith("\n") and len(lines) == len(table.splitlines()) + 3
    assert lines[-1] == "| paper SPSMA (Table 6) | " + " | ".join(
        f"{v:.2f}" for v in paper.TABLES["v"][1]["SPSMA"]) + " |"
    assert all(line.count("|") == lines[0].count("|") for line in lines)   # as many columns


def test_caption_names_the_table_and_refuses_another_path():
    assert "Table 4" in paper.caption("u") and "Table 6" in paper.caption("v")
    with pytest.raises(ValueError, match="no results table for path 'w'"):
        paper.caption("w")
