"""``it2pf-assist``: eager and exported models, reference mode, JSON output, argument errors."""

import json

import numpy as np
import pytest

from torch_it2pf.cli.assist import main
from torch_it2pf.registry import make_model
from torch_it2pf.sim import CONTROL_DT, make_env, make_operator, record_episode

STEPS = 60


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    env = make_env("ball", 0)
    rec = record_episode(env, make_operator(env, 0), max_frames=STEPS)
    model = make_model("neural_network", progress=False, max_epochs=10)
    model.fit(rec.leader_target, rec.follower_target, CONTROL_DT)
    model.metadata = {"model_name": "neural_network", "input_features": ["action"],
                      "input_names": ["leader_x", "leader_y", "leader_z"],
                      "output_features": ["action"],
                      "output_names": ["follower_x", "follower_y", "follower_z"]}
    return model.save(tmp_path_factory.mktemp("ckpt") / "nn")


def _run(args, tmp_path):
    out = tmp_path / "out.json"
    assert main(["--task", "ball", "--episodes", "1", "--seed", "0", "--max-steps", str(STEPS),
                 "--json", str(out), *args]) == 0
    return json.loads(out.read_text())


def test_eager_and_exported_runs_agree(checkpoint, tmp_path, capsys):
    from torch_it2pf.export import export_checkpoint

    eager = _run(["--checkpoint", str(checkpoint), "--no-safety"], tmp_path)
    assert "neural_network, eager, safety off" in capsys.readouterr().out
    export_checkpoint(checkpoint, tmp_path / "nn.pt")
    exported = _run(["--exported", str(tmp_path / "nn.pt"), "--no-safety"], tmp_path)
    assert exported["driver"] == "neural_network, TorchScript, safety off"
    assert eager["summary"]["episodes"] == 1
    np.testing.assert_allclose(list(exported["summary"]["rmse"].values()),
                               list(eager["summary"]["rmse"].values()), rtol=1e-6, atol=1e-9)
    assert eager["episodes"][0]["duration"] == pytest.approx(STEPS * CONTROL_DT)


def test_reference_mode_needs_no_model(tmp_path, capsys):
    result = _run(["--reference"], tmp_path)
    assert result["summary"]["position_rmse"] == 0.0
    assert "reference (scripted second limb)" in capsys.readouterr().out


@pytest.mark.parametrize("args, match", [
    (["--episodes", "0", "--reference"], "--episodes must be >= 1"),
    ([], "give --checkpoint or --exported"),
    (["--checkpoint", "/nonexistent/model"], "does not exist"),
])
def test_argument_errors_exit_2(args, match, capsys):
    with pytest.raises(SystemExit) as err:
        main(["--task", "ball", *args])
    assert err.value.code == 2
    assert match in capsys.readouterr().err


def test_safety_without_training_data_in_metadata_is_an_error(checkpoint, capsys):
    with pytest.raises(SystemExit) as err:
        main(["--task", "ball", "--checkpoint", str(checkpoint), "--episodes", "1"])
    assert err.value.code == 2
    assert "calibrate the safety layer" in capsys.readouterr().err
