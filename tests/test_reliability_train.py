"""it2pf-train writes a run as a unit: refuses to clobber, checks data and output before the fit."""

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from torch_it2pf.cli import train as train_cli
from torch_it2pf.training import trainer

BALL = Path(__file__).resolve().parents[1] / "datasets" / "hand_foot_ball"
FAST = [
    "--input",
    "observation.leader_ee",
    "--output",
    "observation.follower_ee",
    "--split.train_episodes",
    "[0,1]",
    "--split.test_episodes",
    "[3]",
    "--model.name",
    "linear_tsk",
    "--model.n_rules",
    "2",
    "--plots",
    "false",
    "--progress",
    "false",
]


def _argv(root, out, *extra):
    return ["--dataset.root", str(root), *FAST, "--output_dir", str(out), *extra]


def _error(capsys, pattern):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and re.search(pattern, err[0]), err
    return err[0]


@pytest.fixture()
def no_fit(monkeypatch):
    """Fails the test if a fit starts: the checks must come first."""

    def fit(*args, **kwargs):
        raise AssertionError("the model was fitted before the error was found")

    monkeypatch.setattr(trainer, "fit_model", fit)


def test_existing_run_is_refused_unless_overwrite_and_a_failed_rerun_keeps_it(
    tmp_path, capsys, monkeypatch
):
    out = tmp_path / "run"
    assert train_cli.main(_argv(BALL, out)) == 0
    capsys.readouterr()
    metrics = (out / "metrics.json").read_text()
    weights = (out / "checkpoint" / "model.safetensors").read_bytes()
    assert train_cli.main(_argv(BALL, out, "--model.n_rules", "3")) == 2
    _error(capsys, r"already holds a run; pass --overwrite to replace it")

    def broken(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(trainer, "write_json", broken)  # fails after the new checkpoint
    assert train_cli.main(_argv(BALL, out, "--model.n_rules", "3", "--overwrite")) == 2
    _error(capsys, r"No space left on device")
    assert (out / "metrics.json").read_text() == metrics
    assert (out / "checkpoint" / "model.safetensors").read_bytes() == weights
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no stage, no lock left
    monkeypatch.undo()
    assert train_cli.main(_argv(BALL, out, "--model.n_rules", "3", "--overwrite")) == 0
    header = json.loads((out / "checkpoint" / "config.json").read_text())
    assert header["config"]["n_rules"] == 3 and header["extra"]["n_rules"] == 3
    assert json.loads((out / "train_config.json").read_text())["overwrite"] is False
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_output_dir_that_is_a_file_or_foreign_fails_before_the_fit(tmp_path, capsys, no_fit):
    (tmp_path / "file").write_text("x")
    assert train_cli.main(_argv(BALL, tmp_path / "file")) == 2
    _error(capsys, r"output_dir .*file is a file")
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("x")
    assert train_cli.main(_argv(BALL, tmp_path / "mine", "--overwrite")) == 2
    _error(capsys, r"holds files that are not an it2pf-train run \(notes.txt\)")
    assert train_cli.main(_argv(BALL, tmp_path / "file" / "sub")) == 2  # parent is a file
    _error(capsys, r".")


def test_a_live_lock_refuses_and_a_dead_one_is_taken_over(tmp_path, capsys, monkeypatch):
    out, lock = tmp_path / "run", tmp_path / ".run.lock"
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        lock.write_text(str(sleeper.pid))
        assert train_cli.main(_argv(BALL, out)) == 2
        _error(capsys, rf"another run \(process {sleeper.pid}\) is writing")
    finally:
        sleeper.kill()
        sleeper.wait()
    reached = []

    def fit(*args, **kwargs):
        reached.append(True)
        raise OSError("stopped after taking the lock")

    monkeypatch.setattr(trainer, "fit_model", fit)
    assert train_cli.main(_argv(BALL, out)) == 2  # the killed holder's lock is taken over
    _error(capsys, "stopped after taking the lock")
    assert reached and sorted(p.name for p in tmp_path.iterdir()) == []


def _with_nan(tmp_path, episode, frame):
    root = tmp_path / "ball"
    shutil.copytree(BALL, root)
    path = next((root / "data").glob("**/*.parquet"))
    table = pq.read_table(path)
    rows = np.flatnonzero(
        (table.column("episode_index").to_numpy() == episode)
        & (table.column("frame_index").to_numpy() == frame)
    )
    values = np.stack(table.column("observation.leader_ee").to_numpy(zero_copy_only=False))
    values[rows[0], 1] = np.nan
    column = pa.array(
        list(values.astype(np.float32)), type=table.schema.field("observation.leader_ee").type
    )
    index = table.schema.get_field_index("observation.leader_ee")
    pq.write_table(table.set_column(index, table.schema.field(index), column), path)
    return root


def test_nan_in_the_test_episode_is_reported_before_the_fit(tmp_path, capsys, no_fit):
    root = _with_nan(tmp_path, episode=3, frame=57)
    assert train_cli.main(_argv(root, tmp_path / "run")) == 2
    _error(capsys, r"input column y is nan at frame 57 of episode 3 \(the test part\)")
    assert not (tmp_path / "run").exists()


def test_concurrent_runs_do_not_both_succeed(tmp_path):
    out = tmp_path / "run"
    command = [sys.executable, "-m", "torch_it2pf.cli.train", *_argv(BALL, out)]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    runs = [
        subprocess.Popen(
            command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
        )
        for _ in range(2)
    ]
    results = [(run.wait(timeout=300), run.stderr.read()) for run in runs]
    for run in runs:
        run.stdout.close()
        run.stderr.close()
    codes = sorted(code for code, _ in results)
    assert codes == [0, 2], results
    assert any(re.search(r"another run|already holds a run", err) for _, err in results)
