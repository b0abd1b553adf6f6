"""The tutorial notebooks run top to bottom in smoke mode and show their plots.

Each notebook is executed by ``nbclient`` in a fresh kernel of *this* interpreter (a kernelspec
written to a temporary directory points at ``sys.executable``, so it is the project's ``.venv``
whatever ``python`` is on ``PATH``), with ``IT2PF_SMOKE=1`` (less data, same code path),
``MPLBACKEND=Agg`` and the working directory ``notebooks/``. A cell error fails the test; so does a
notebook that displays no image. The committed files must carry no outputs.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import nbformat
import pytest
from jupyter_client.kernelspec import KernelSpecManager
from jupyter_client.manager import AsyncKernelManager
from nbclient import NotebookClient

NOTEBOOK_DIR = Path(__file__).resolve().parents[1] / "notebooks"
EXPECTED = (
    "01_quickstart.ipynb",
    "02_hand_foot_table1.ipynb",
    "03_peg_transfer_handover.ipynb",
    "04_tuning_by_gradient.ipynb",
    "05_build_your_own.ipynb",
)
KERNEL = "it2pf-test-python"
_PROBE = "import sys\nprint(sys.executable)"


def _read(name: str) -> nbformat.NotebookNode:
    return nbformat.read(NOTEBOOK_DIR / name, as_version=4)


def _kernel_manager(directory: Path) -> AsyncKernelManager:
    spec = directory / KERNEL
    spec.mkdir(parents=True)
    (spec / "kernel.json").write_text(
        json.dumps(
            {
                "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
                "display_name": "torch-it2pf tests",
                "language": "python",
            }
        )
    )
    return AsyncKernelManager(
        kernel_name=KERNEL, kernel_spec_manager=KernelSpecManager(kernel_dirs=[str(directory)])
    )


def test_the_five_notebooks_are_there() -> None:
    assert tuple(sorted(p.name for p in NOTEBOOK_DIR.glob("*.ipynb"))) == EXPECTED


@pytest.mark.parametrize("name", EXPECTED)
def test_committed_clean(name: str) -> None:
    nb = _read(name)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code, f"{name} has no code cell"
    assert "IT2PF_SMOKE" in code[0].source, f"{name}: the first code cell must read IT2PF_SMOKE"
    dirty = [
        i
        for i, c in enumerate(nb.cells)
        if c.cell_type == "code" and (c.outputs or c.execution_count is not None)
    ]
    assert not dirty, f"{name}: clear the outputs of cells {dirty} before committing"


@pytest.mark.parametrize("name", EXPECTED)
def test_notebook_runs_in_smoke_mode(
    name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The kernel inherits this environment; its temporary files land in tmp_path.
    for key, value in {
        "IT2PF_SMOKE": "1",
        "MPLBACKEND": "Agg",
        "OMP_NUM_THREADS": "1",
        "TMPDIR": str(tmp_path),
    }.items():
        monkeypatch.setenv(key, value)
    nb = _read(name)
    n_cells = len(nb.cells)
    nb.cells.append(nbformat.v4.new_code_cell(_PROBE))
    client = NotebookClient(
        nb,
        km=_kernel_manager(tmp_path / "kernels"),
        timeout=600,
        resources={"metadata": {"path": str(NOTEBOOK_DIR)}},
    )
    client.execute()  # raises CellExecutionError on the first failing cell

    probe = "".join(o.get("text", "") for o in nb.cells[-1].outputs).strip()
    assert probe == sys.executable, f"the kernel ran {probe!r}, not {sys.executable!r}"
    images = [
        o
        for c in nb.cells[:n_cells]
        if c.cell_type == "code"
        for o in c.outputs
        if "image/png" in o.get("data", {})
    ]
    assert images, f"{name} displayed no image"
