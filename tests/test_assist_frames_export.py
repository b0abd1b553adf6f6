"""An assisted episode of a model with a task frame and a context feature, through the exported
TorchScript file (and the torch.export program of its step), with a noisy, late and lossy
tracker (issue 14.1 and its tests)."""

from pathlib import Path

import numpy as np
import pytest
import torch
from _context import ball_frame_config

from torch_it2pf.assist import Assistant, SafetyConfig, StreamingPredictor, calibrate, run_episode
from torch_it2pf.assist.data import training_inputs
from torch_it2pf.export import export_model
from torch_it2pf.export.exported_program import export_program, load_exported
from torch_it2pf.sim import PoseTracker, TrackerConfig, make_env, make_operator
from torch_it2pf.training.config import TrainConfig
from torch_it2pf.training.overrides import build_config
from torch_it2pf.training.trainer import train

SEED, STEPS = 3001, 160
TRACKING = TrackerConfig(noise=0.002, latency=0.02, dropout=0.1)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("frame_run")
    config = build_config(
        TrainConfig, ball_frame_config(out / "run", {"name": "gp_it2pfl", "n_rules": 4})
    )
    result = train(config, log=lambda line: None)
    path = out / "model.pt"
    export_model(result.model, path)
    export_program(result.model, out / "step.pt2")
    return result.model, torch.jit.load(str(path)), load_exported(out / "step.pt2")


def _episode(model):
    predictor = StreamingPredictor(model)
    calibration = calibrate(predictor, training_inputs(predictor.metadata))
    env = make_env("ball", SEED)
    assistant = Assistant.build(
        predictor, env, SafetyConfig(), calibration, PoseTracker(TRACKING, SEED)
    )
    origins = []
    episode = run_episode(
        env,
        make_operator(env, SEED),
        assistant,
        max_steps=STEPS,
        on_step=lambda e, t: origins.append(
            None if assistant.context is None else assistant.context["start"].copy()
        ),
    )
    return episode, assistant, origins, env


def test_exported_file_names_the_frame_and_context_and_drives_like_the_eager_model(run):
    eager, exported, _ = run
    ep_x, asst_x, origins, env = _episode(exported)
    assert asst_x.predictor.exported
    assert asst_x.predictor.metadata["frames"]["object"]["origin_spec"] == ["context.start[x,y]"]
    assert len(ep_x) == STEPS
    # latency of 2 steps: no tracker reading yet, so no context and the follower holds
    assert origins[:2] == [None, None] and ep_x.interventions[:2, 0].all()
    start = env.reset(SEED)["object_pose"][:2]
    assert np.abs(asst_x.context["start"] - start).max() < 4 * TRACKING.noise
    # the model predicts in the frame; the loop adds the latched origin back
    np.testing.assert_allclose(asst_x.raw_target[:2], asst_x.last.y[:2] + asst_x.context["start"])
    ep_e, _, _, _ = _episode(eager)
    np.testing.assert_allclose(ep_x.follower_command, ep_e.follower_command, atol=1e-9)
    assert ep_x.follower_command.std(0).max() > 1e-3  # it moved


def test_a_live_object_input_holds_through_dropouts_and_the_episode_continues(run):
    predictor = StreamingPredictor(run[0])
    predictor.metadata = {
        **predictor.metadata,
        "input_spec": ["action[leader_x,leader_y]", "observation.object_pose[z]"],
    }
    env = make_env("ball", SEED)
    assistant = Assistant.build(
        predictor, env, SafetyConfig(), None, PoseTracker(TrackerConfig(dropout=0.3), SEED)
    )
    assert assistant.signals.live_object
    episode = run_episode(env, make_operator(env, SEED), assistant, max_steps=120)
    held = episode.interventions[:, 0]
    assert len(episode) == 120 and 15 < held.sum() < 60
    assert np.all(np.isfinite(episode.follower_command))


def test_the_lerobot_teleoperator_refuses_a_model_with_frames(run):
    from torch_it2pf.assist.bimanual import BimanualAssist

    with pytest.raises(ValueError, match="no tracker"):
        BimanualAssist(StreamingPredictor(run[1]), ["j1"], ["j1"], "left_", "right_", [0.0], None)


def test_the_exported_program_drives_like_the_torchscript_file(run):
    _, exported, program = run
    ep_x, _, _, _ = _episode(exported)
    ep_p, asst_p, _, _ = _episode(program)
    assert asst_p.predictor.kind == "torch.export program"
    assert asst_p.predictor.metadata["frames"]["object"]["origin_spec"] == ["context.start[x,y]"]
    np.testing.assert_allclose(ep_p.follower_command, ep_x.follower_command, atol=1e-9)
    with pytest.raises(ValueError, match="not a file it2pf-export writes"):
        load_exported(Path(__file__).parent / "_context.py")
