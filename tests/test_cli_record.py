"""it2pf-record as a user runs it: documented options work, the console shows no library noise."""

import json
import os
import subprocess
import sys

import pytest

from torch_it2pf.cli import record as record_cli


def test_record_options_and_quiet_console(tmp_path):
    root, image = tmp_path / "rec", tmp_path / "scene.png"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "torch_it2pf.cli.record",
            "--task",
            "ball",
            "--episodes",
            "1",
            "--evaluate",
            "2",
            "--max-frames",
            "40",
            "--root",
            str(root),
            "--repo-id",
            "test/rec",
            "--render-image",
            str(image),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    assert proc.returncode == 0, proc.stderr
    for noise in ("Traceback", "torchcodec", "FFmpeg", "Map:"):
        assert noise not in proc.stderr, proc.stderr
    assert "evaluation over 2 episodes: success" in proc.stdout
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["total_episodes"] == 1 and info["total_frames"] == 40
    card = (root / "README.md").read_text()
    assert "(test/rec)" in card and "Operator evaluation (2 episodes" in card
    assert image.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--threads", "0"], "error: --threads must be >= 1, got 0"),
        (["--evaluate", "1", "--episodes", "2"], "error: --evaluate (1) must be >= --episodes (2)"),
    ],
)
def test_record_argument_errors_are_one_line(tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit) as exit_:
        record_cli.main(["--task", "ball", "--root", str(tmp_path / "r"), *argv])
    assert exit_.value.code == 2
    assert capsys.readouterr().err.strip().splitlines() == [message]
    assert not (tmp_path / "r").exists()


def test_progress_bars_stay_off_after_lerobot_reads_a_dataset():
    """LeRobot's loaders turn datasets' bars back on when they finish reading; between DAgger's
    writes that printed a "Map: 100%" bar per saved episode."""
    script = (
        "from torch_it2pf.data.recording import quiet_recording_notices\n"
        "quiet_recording_notices()\n"
        "from lerobot.utils.utils import SuppressProgressBars\n"
        "from datasets.utils import are_progress_bars_disabled\n"
        "with SuppressProgressBars():\n"
        "    pass\n"
        "print(are_progress_bars_disabled())\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "HF_DATASETS_DISABLE_PROGRESS_BARS"}
    proc = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120, env=env
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "True"
    assert "Cannot enable progress bars" not in proc.stderr
