"""Sweeps: tf* over a grid of one or two swept quantities of a base scenario
(``flexspace sweep SWEEP.toml``).

- :mod:`.spec`: the swept quantities, SWEEP.toml and the grid of points;
- :mod:`.table`: the CSV table, one row per finished point;
- :mod:`.run`: planning the points not yet in the table (resumable).

The figures are in :mod:`flexspace_rs.report.sweeps`.
"""

from .run import SweepResult, run_sweep
from .spec import FORMAT, MAX_POINTS, Axis, Point, Quantity, SweepSpec, load_spec, parse_spec, quantity
from .table import CSV_NAME, FINAL, SPEC_NAME, Finished, columns, read_table, row_of, status_of, write_table

__all__ = [
    "Axis", "CSV_NAME", "FINAL", "FORMAT", "MAX_POINTS", "Finished", "Point", "Quantity", "SPEC_NAME", "SweepResult", "SweepSpec",
    "columns", "load_spec", "parse_spec", "quantity", "read_table", "row_of", "run_sweep", "status_of", "write_table",
]
