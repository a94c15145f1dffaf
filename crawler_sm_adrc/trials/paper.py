"""The paper's own results: Tables 4 (U path) and 6 (V path) of Yang et al., "Research on
Trajectory Tracking Control Method for Crawler Robot Based on Improved PSO Sliding Mode
Disturbance Rejection Control", Sensors 2025, 25, 2113, as printed (field trials on uneven
ground). Shown beside this package's Tables 4/6 by the demo, the comparison and the report.

Values in the units of :data:`metrics.TABLE_COLUMNS` (cm, yaw in rad; the paper's headers say
"rad" for the position errors, which are cm). Cells the paper's own text or geometry
contradicts are marked in :data:`SIC` (docs/errata.md): shown, never used as targets.
"""

from __future__ import annotations

from crawler_sm_adrc.core import metrics

#: path -> (table number, {controller: row in TABLE_COLUMNS order}).
TABLES = {
    "u": (4, {"SPSMA": (4.02, 1.08, 7.81, 1.32, 8.28, 1.41, 0.56, 3.19),
              "PSMA": (5.33, 1.84, 9.10, 1.97, 10.25, 2.35, 0.78, 4.02),
              "SMA": (11.7, 4.18, 12.88, 3.24, 13.40, 4.09, 2.21, 5.56)}),
    "v": (6, {"SPSMA": (6.16, 2.75, 3.95, 1.59, 9.26, 2.94, 0.87, 4.28),
              "PSMA": (7.50, 3.07, 7.48, 2.66, 11.21, 1.47, 4.48, 5.76),
              "SMA": (8.91, 4.42, 11.67, 3.12, 14.72, 6.13, 5.61, 7.32)}),
}
#: (path, controller, column key) of the cells marked (sic): a mean position error below the
#: row's own mean lateral error, yaw errors above pi.
SIC = {("v", "PSMA", "mean_position"), ("v", "PSMA", "max_yaw"), ("v", "SMA", "max_yaw")}
#: The paper's order of the rows (its tables list SPSMA first; the package lists SMA first).
ORDER = ("SMA", "PSMA", "SPSMA")


def table_number(path_name: str) -> int:
    """4 for 'u', 6 for 'v'; ValueError for another path (the paper has no table for it)."""
    if path_name not in TABLES:
        raise ValueError(f"the paper has no results table for path '{path_name}' (only u, v)")
    return TABLES[path_name][0]


def rows(path_name: str) -> list[tuple[str, list[str]]]:
    """(row name, cells) of the paper's table for a path, cells formatted as the package's
    tables (two decimals) with (sic) where :data:`SIC` marks them."""
    number, table = TABLES[path_name][0], TABLES[path_name][1]
    out = []
    for name in ORDER:
        cells = []
        for (key, _, _), value in zip(metrics.TABLE_COLUMNS, table[name]):
            cells.append(f"{value:.2f}" + (" (sic)" if (path_name, name, key) in SIC else ""))
        out.append((f"paper {name} (Table {number})", cells))
    return out


def beside(table: str, path_name: str) -> str:
    """A :func:`metrics.format_table` Markdown table with the paper's rows of the same path
    appended (field trials, the paper's terrain: beside, not comparable row by row)."""
    lines = table.rstrip("\n").split("\n")
    lines += ["| " + " | ".join([name] + cells) + " |" for name, cells in rows(path_name)]
    return "\n".join(lines) + "\n"


def caption(path_name: str) -> str:
    return (f"The rows 'paper ...' are the paper's Table {table_number(path_name)} as printed "
            f"(its field trials on its ground; (sic): a cell its own text contradicts, "
            f"docs/errata.md).")
