"""The per-task train configs ``trainers/assist/<task>.train.json`` run as they are: they build,
select columns that exist in their datasets (context and frames included, all finite), and the
checkpoint metadata they would write resolves against the closed loop's signals (issue 14.4)."""

from pathlib import Path

import numpy as np
import pytest

from torch_it2pf.assist.signals import SignalMap
from torch_it2pf.sim import make_env
from torch_it2pf.training.config import TrainConfig
from torch_it2pf.training.overrides import build_config, load_config_file
from torch_it2pf.training.prepared import prepare_data
from torch_it2pf.training.trainer import weights_by_name

REPO = Path(__file__).resolve().parents[1]
CONFIGS = sorted((REPO / "trainers" / "assist").glob("*.train.json"))


def test_every_hand_foot_task_has_a_config():
    assert {p.name.split(".")[0] for p in CONFIGS} >= {"ball", "block", "conveyor"}


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_config_prepares_and_resolves_in_the_loop(path, monkeypatch):
    monkeypatch.chdir(REPO)  # dataset roots are relative to the repository, as it2pf-train runs
    data = load_config_file(path)
    config = build_config(TrainConfig, data)
    prepared = prepare_data(config)
    train = prepared.part("train")
    assert len(train) > 0 and np.isfinite(train.x).all() and np.isfinite(train.y).all()
    assert len(prepared.input_names) == train.x.shape[1]
    weights = config.model.params.get("antecedent_weights")  # by name or one per input column
    if isinstance(weights, dict):
        weights = weights_by_name(weights, prepared.input_names)
    assert weights is None or len(weights) == train.x.shape[1]
    metadata = prepared.metadata(data["model"]["name"])
    assert set(metadata.get("context") or {}) == set(data.get("context", {}))
    assert set(metadata.get("frames") or {}) == set(data.get("frames", {}))
    env = make_env(path.name.split(".")[0], 0)
    signals = SignalMap.from_metadata(
        metadata, env.target_names, train.x.shape[1], train.y.shape[1]
    )
    assert len(signals.output_index) == train.y.shape[1]
    env.close()
