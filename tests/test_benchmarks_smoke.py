"""Every benchmark script runs with ``--quick`` and writes a JSON result with its environment.

The scripts run in this process (``runpy``, as ``__main__`` with their own ``sys.argv``), which
spares each one the few seconds of importing torch, GPyTorch and the package again.
"""

import json
import runpy
import sys
from pathlib import Path

import pytest
import torch

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
SCRIPTS = sorted(p.name for p in BENCHMARKS.glob("*.py") if not p.name.startswith("_"))


@pytest.fixture
def benchmark_env(monkeypatch):
    """``benchmarks/`` importable (the scripts import ``_common``), torch threads restored."""
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    threads = torch.get_num_threads()
    yield
    torch.set_num_threads(threads)


def test_every_benchmark_is_covered():
    assert {"model.py", "streaming.py", "peers.py"} <= set(SCRIPTS)


@pytest.mark.parametrize("script", SCRIPTS)
def test_benchmark_quick_run_writes_json(script, tmp_path, monkeypatch, capsys, benchmark_env):
    output = tmp_path / f"{Path(script).stem}.json"
    monkeypatch.setattr(sys, "argv", [script, "--quick", "--threads", "1", "--output", str(output)])
    runpy.run_path(str(BENCHMARKS / script), run_name="__main__")
    assert f"wrote {output}" in capsys.readouterr().out
    payload = json.loads(output.read_text())
    assert payload["quick"] is True
    assert payload["environment"]["torch_threads"] == 1
    assert len(payload) > 2  # results beside "environment" and "quick"
