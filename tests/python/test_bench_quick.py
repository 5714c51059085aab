"""benches/bench.py --quick runs end to end (so that the benchmark cannot rot).
Timings are not asserted: the machine is shared."""

from __future__ import annotations

import importlib.util
import math
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_bench_quick_runs_and_reports_every_kernel(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("flexspace_bench", ROOT / "benches" / "bench.py")
    bench = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = bench
    spec.loader.exec_module(bench)
    out = tmp_path / "BENCHMARKS.md"
    rows = bench.main(["--quick", "--out", str(out)])
    names = {r.name for r in rows}
    assert {"mass_matrix", "accelerations", "zero_dynamics", "simulate", "stable_inverse",
            "stable_inverse_derivatives", "plan"} <= names
    for r in rows:
        if r.name == "plan" and not r.ours:
            assert "skipped" in r.note
            continue
        assert r.ours and all(x > 0 and math.isfinite(x) for x in r.ours), r.name
        if r.base:
            assert r.ratio is not None and r.ratio > 0
    printed = capsys.readouterr().out
    assert bench.BEGIN in printed and "baseline / ours" in printed
    assert not out.exists()  # --quick writes nothing
