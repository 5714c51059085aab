"""Everything that draws or writes a report; the only package that imports
matplotlib (lazily, Agg backend).

- :mod:`.plan`: the report of a planning study (text summary, figures, report.md, JSON).
- :mod:`.sweeps`: the figures and summary of a sweep.
"""

from .plan import *  # noqa: F401,F403 (the public names of a study's report: summary_text, write_report, ...)
