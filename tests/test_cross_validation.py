"""Leave-one-episode-out cross-validation: every fold equals an independent fit on the raw
parquet rows of the other episodes, scored on the held-out one."""

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from _context import with_episode_constant_column
from _parquet import parquet_columns

from torch_it2pf.data.splits import Segment
from torch_it2pf.metrics import mean_axis_rmse
from torch_it2pf.registry import make_model
from torch_it2pf.training.config import DataConfig, DatasetConfig, ModelConfig
from torch_it2pf.training.cross_validation import cross_validate, run_cross_validation
from torch_it2pf.training.prepared import prepare_data

ROOT = Path(__file__).resolve().parents[1]
PEG = ROOT / "datasets" / "peg_transfer"


def test_folds_equal_independent_leave_one_episode_out_fits(tmp_path):
    recipe = {
        "experiment": "tiny",
        "output_dir": str(tmp_path / "cv"),
        "input": "observation.leader_ee[x,y,z]",
        "output": "observation.follower_ee[z]",
        "tasks": {"Peg": {"root": str(PEG)}, "Missing": {"root": str(tmp_path / "no")}},
        "models": {"TSK2": {"name": "linear_tsk", "n_rules": 2}},
    }
    path = tmp_path / "recipe.json"
    path.write_text(json.dumps(recipe))
    messages = []
    tasks = run_cross_validation(path, log=messages.append)
    assert list(tasks) == ["Peg"] and any("[Missing] skipped" in m for m in messages)
    folds = tasks["Peg"]["candidates"]["TSK2"]["folds"]
    cols = parquet_columns(
        PEG, ["observation.leader_ee", "observation.follower_ee", "episode_index"]
    )
    episode = cols["episode_index"][:, 0].astype(np.int64)
    x, y = cols["observation.leader_ee"][:, :3], cols["observation.follower_ee"][:, 2:3]
    assert [f["episode"] for f in folds] == sorted(np.unique(episode).tolist())
    for fold in folds[:2]:
        train, test = episode != fold["episode"], episode == fold["episode"]
        model = make_model("linear_tsk", n_rules=2).fit(x[train], y[train], 0.01, episode[train])
        expected = mean_axis_rmse(y[test], model.predict(x[test], 0.01, episode[test]))
        assert fold["mean_axis_rmse"] == pytest.approx(expected, rel=1e-9)
        assert fold["n_samples"] == int(test.sum())
    scores = [f["mean_axis_rmse"] for f in folds]
    summary = tasks["Peg"]["candidates"]["TSK2"]
    assert summary["mean_axis_rmse"] == pytest.approx(np.mean(scores))
    assert summary["fold_std"] == pytest.approx(np.std(scores))
    table = (tmp_path / "cv" / "results.md").read_text()
    assert f"**{np.mean(scores):.4g}" in table


def test_single_episode_dataset_is_refused():
    data = SimpleNamespace(source=SimpleNamespace(root="one", episodes=[Segment(0, 0, 500)]))
    with pytest.raises(ValueError, match="needs >= 2 episodes, the dataset has 1"):
        cross_validate(data, ModelConfig("linear_tsk", {}))


@pytest.fixture(scope="module")
def peg_data():
    return prepare_data(
        DataConfig(
            dataset=DatasetConfig(str(PEG)),
            input="observation.leader_ee[x,y,z]",
            output="observation.follower_ee[z]",
        )
    )


def test_a_fold_whose_training_episodes_share_a_context_value_is_skipped(peg_data):
    """Every episode but the last shares the column's value: only the fold holding out the
    last episode trains on a constant column; it is skipped and named, the others are scored."""
    episodes = [s.episode for s in peg_data.source.episodes]
    last = episodes[-1]
    shared = with_episode_constant_column(
        peg_data, {e: 2.0 if e == last else 1.0 for e in episodes}
    )
    messages = []
    folds = cross_validate(shared, ModelConfig("linear_tsk", {"n_rules": 2}), log=messages.append)
    assert [f["episode"] for f in folds] == episodes[:-1]
    name = shared.input_names[0]
    assert [m for m in messages if "skipping" in m] == [
        f"{PEG}: skipping held-out episode {last}: ['{name}'] constant"
    ]


def test_every_fold_constant_names_the_column(peg_data):
    constant = with_episode_constant_column(
        peg_data, {s.episode: 1.0 for s in peg_data.source.episodes}
    )
    with pytest.raises(ValueError, match=r"constant in the training episodes of every"):
        cross_validate(constant, ModelConfig("linear_tsk", {}), log=lambda _: None)


def test_the_recipe_skips_the_fold_whose_training_episodes_share_the_goal(tmp_path):
    """The shipped peg transfer's target peg (its goal y) is the same in episodes 0, 1, 3 and 4
    and differs in 2: holding out 2 leaves the goal constant in the training episodes."""
    goal = parquet_columns(PEG, ["observation.goal_pose", "episode_index"])
    episode = goal["episode_index"][:, 0].astype(int)
    first = {e: goal["observation.goal_pose"][episode == e][0, 1] for e in np.unique(episode)}
    assert [e for e in first if first[e] != first[0]] == [2]
    recipe = {
        "output_dir": str(tmp_path / "cv"),
        "input": ["observation.leader_ee[x,y,z]", "observation.goal_pose[y]"],
        "output": "observation.follower_ee[z]",
        "tasks": {"Peg": {"root": str(PEG)}},
        "models": {"TSK2": {"name": "linear_tsk", "n_rules": 2}},
    }
    path = tmp_path / "recipe.json"
    path.write_text(json.dumps(recipe))
    tasks = run_cross_validation(path, log=lambda _: None)
    folds = tasks["Peg"]["candidates"]["TSK2"]["folds"]
    assert [f["episode"] for f in folds] == [0, 1, 3, 4]
    assert tasks["Peg"]["skipped_folds"] == {"2": ["observation.goal_pose.y"]}
    saved = json.loads((tmp_path / "cv" / "results.json").read_text())
    assert saved["tasks"]["Peg"]["skipped_folds"] == {"2": ["observation.goal_pose.y"]}
    assert "- Peg: held-out episode(s) [2]" in (tmp_path / "cv" / "results.md").read_text()
