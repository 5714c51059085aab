"""Sweeps: tf* over a grid of one or two swept quantities of a base scenario
(``flexspace sweep SWEEP.toml``). Figures: :mod:`flexspace_rs.report.sweeps`."""

from .spec import *  # noqa: F401,F403
