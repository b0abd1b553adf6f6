"""The package layering CONTRIBUTING.md describes: training and export never load the simulator."""

import subprocess
import sys


def test_training_and_export_do_not_import_mujoco():
    code = (
        "import sys, torch_it2pf.training, torch_it2pf.export, torch_it2pf.data; "
        "loaded = [m for m in sys.modules "
        "if m == 'mujoco' or m.startswith('torch_it2pf.sim')]; "
        "print(loaded); sys.exit(1 if loaded else 0)"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stdout + result.stderr
