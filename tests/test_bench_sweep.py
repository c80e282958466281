"""A smoke run of tools/bench_sweep.py on a tiny sweep: every engine runs, the ceiling row and the summary exist."""

from __future__ import annotations

import subprocess
import sys

import pytest

from conftest import ROOT


@pytest.mark.slow
def test_bench_sweep_runs_every_engine_and_reports_ratios() -> None:
    done = subprocess.run([sys.executable, str(ROOT / "tools" / "bench_sweep.py"), "--runs", "4", "--robots", "4",
                           "--duration", "0.5", "--rounds", "1", "--workers", "1"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    rows = [line for line in done.stdout.splitlines() if line.startswith("| 1 |")]
    assert [row.split("|")[2].strip() for row in rows] == [
        "serial loop, one process", "two plain processes, no Dask", "dask, 1 worker"]
    assert any(line.startswith("| end | serial loop, one process |") for line in done.stdout.splitlines())
    summary = done.stdout.split("Median over rounds")[1]
    assert "| two plain processes | " in summary and "| dask, 1 worker | " in summary
    ratio = float(summary.split("| dask, 1 worker | ")[1].split("|")[0])
    assert ratio > 0
