"""Experiment config validation, task columns, and the markdown report of a results dict."""

import json

import pytest

from torch_it2pf.assist import INTERVENTIONS
from torch_it2pf.assist.experiment_config import ExperimentConfig, TaskData
from torch_it2pf.assist.fitting import selection_spec, task_columns
from torch_it2pf.assist.report import markdown

BALL = {
    "dataset": "datasets/hand_foot_ball",
    "recording_seed": 0,
    "train_episodes": [0, 1],
    "test_episodes": [2],
}


def _write(tmp_path, **raw):
    path = tmp_path / "cfg.json"
    path.write_text(
        json.dumps({"seeds": {"first": 1000, "count": 3}, "tasks": {"ball": BALL}, **raw})
    )
    return path


def test_config_from_json(tmp_path):
    cfg = ExperimentConfig.from_json(
        _write(tmp_path, models={"gp_it2pfl": {"n_rules": 8}}, safety={"max_speed": 0.5})
    )
    assert cfg.seeds == (1000, 1001, 1002)
    assert cfg.safety.max_speed == 0.5 and cfg.tasks["ball"].train_episodes == (0, 1)
    assert cfg.check_tasks(None) == ["ball"]
    with pytest.raises(ValueError, match="not in the config"):
        cfg.check_tasks(["block"])


@pytest.mark.parametrize(
    "raw, match",
    [
        ({"seeds": [0, 1000]}, "recorded the ball dataset"),
        ({"seeds": []}, "seeds must not be empty"),
        ({"models": {"svm": {}}}, "unknown models"),
        ({"select": {"neural_network": [{}]}}, "not listed in models"),
        ({"input_feature": "observation.state"}, "input_feature"),
        ({"output_feature": "observation.leader_ee"}, "output_feature"),
        ({"safety": {"max_speed": -1}}, "max_speed"),
        ({"colour": "red"}, "colour"),
    ],
)
def test_config_errors_name_the_problem(tmp_path, raw, match):
    with pytest.raises(ValueError, match=match):
        ExperimentConfig.from_json(_write(tmp_path, **raw))


def test_task_data_rejects_overlapping_or_empty_splits():
    with pytest.raises(ValueError, match="both train and test"):
        TaskData("d", 0, (0, 1), (1,))
    with pytest.raises(ValueError, match="must not be empty"):
        TaskData("d", 0, (), (1,))


def test_task_columns_follow_the_feature_names(tmp_path):
    cfg = ExperimentConfig.from_json(_write(tmp_path))
    peg = ExperimentConfig(
        tasks={"peg_transfer": TaskData("d", 0, (0,), (1,))},
        seeds=(5,),
        input_feature="observation.leader_ee",
    )
    cols = task_columns(peg, "peg_transfer")
    assert cols["input"] == ("observation.leader_ee", ["x", "y", "z", "theta"])
    assert cols["output"] == (
        "action",
        ["follower_x", "follower_y", "follower_z", "follower_theta"],
    )
    ball = task_columns(cfg, "ball")
    assert selection_spec(*ball["input"]) == "action[leader_x,leader_y,leader_z]"


def _run(success, rmse_y, end):
    episode = {"object_end": end}
    zero = dict.fromkeys(INTERVENTIONS, 0.0)
    return {
        "summary": {
            "episodes": 1,
            "successes": int(success),
            "completion_time_mean": 8.0,
            "completion_time_std": 0.0,
            "rmse": {"x": 0.001, "y": rmse_y, "z": 0.002},
            "interventions": {**zero, "ood_hold": 2.0, "velocity": 1.0},
            "follower_lift_rate": 1.0,
        },
        "episodes": [episode],
    }


def test_markdown_rows():
    result = {
        "seeds": [1000],
        "dataset": "d",
        "recording_seed": 0,
        "train_episodes": [0],
        "test_episodes": [1],
        "input": {"feature": "action", "names": ["leader_x"]},
        "output": {"feature": "action", "names": ["follower_x"]},
        "runs": {
            "reference": _run(True, 0.0, [0.0, 0.0, 0.0]),
            "gp_it2pfl": {
                **_run(False, 0.025, [0.03, 0.04, 0.0]),
                "selected": {"n_rules": 8},
                "held_out_rmse": {"follower_x": 0.001, "follower_y": 0.02, "follower_z": 0.003},
            },
        },
    }
    text = markdown({"ball": result}, "CMD")
    rows = [line for line in text.splitlines() if line.startswith("| gp_it2pfl")]
    cells = [c.strip() for c in rows[0].strip("|").split("|")]
    assert cells[1] == "0/1" and cells[2] == "-"
    assert cells[3] == "1.0 / 25.0 / 2.0"
    assert cells[6] == "50"  # |(0.03, 0.04, 0)| = 50 mm from the reference's end
    assert cells[7] == "2.0" and cells[9] == "1.0"
    assert cells[11] == "1.0 / 20.0 / 3.0"
    assert 'gp_it2pfl {"n_rules": 8}' in text and "`CMD`" in text


def test_plot_traces_writes_a_png(tmp_path):
    import numpy as np

    from torch_it2pf.assist import AssistEpisode
    from torch_it2pf.assist.traces import plot_traces

    n = 50
    ref = np.stack([np.linspace(0, 0.1, n)] * 3, axis=1)
    episode = AssistEpisode(
        task="ball",
        assisted=True,
        leader_target=ref,
        follower_command=ref + 0.01,
        follower_reference=ref,
        success=np.zeros(n, bool),
        distance=np.zeros(n),
        width=np.zeros(n),
        interventions=np.zeros((n, len(INTERVENTIONS)), bool),
        contact=np.ones((n, 2), bool),
        object_pos=np.zeros((n, 3)) + [0, 0, 0.1],
        object_z0=0.0,
        follower_names=("x", "y", "z"),
        predicted_index=(0, 1, 2),
    )
    path = plot_traces({"model": episode}, ["y", "z"], tmp_path / "t.png", title="T")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_model_fitted_by_the_assistance_experiment_exports_with_its_workspace(tmp_path):
    """The experiment writes the trainer's metadata keys, which the exporter reads."""
    import numpy as np

    from torch_it2pf.assist.fitting import fit_task_model, load_task_episodes
    from torch_it2pf.export import export_model

    cfg = ExperimentConfig.from_json(_write(tmp_path))
    cols, data = task_columns(cfg, "ball"), cfg.tasks["ball"]
    episodes = load_task_episodes(cfg, "ball")
    model = fit_task_model("linear_tsk", {}, data, cols, episodes)
    module = export_model(model, tmp_path / "model.pt")
    y = np.concatenate(episodes["y_train"])
    assert module.bounds_source == "metadata"
    np.testing.assert_allclose(module.workspace_lower.numpy(), y.min(0), rtol=0, atol=0)
    np.testing.assert_allclose(module.workspace_upper.numpy(), y.max(0), rtol=0, atol=0)


def test_trace_labels_tell_checkpoints_of_the_same_name_apart(tmp_path):
    from torch_it2pf.assist.traces import driver_labels

    a, b = tmp_path / "runs" / "A" / "checkpoint", tmp_path / "runs" / "B" / "checkpoint"
    assert driver_labels([str(a), str(b)]) == ["A/checkpoint", "B/checkpoint"]
    assert driver_labels([str(a), str(tmp_path / "nn")]) == ["checkpoint", "nn"]
    with pytest.raises(ValueError, match="same directory twice"):
        driver_labels([str(a), str(a)])
