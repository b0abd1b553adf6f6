"""Fitting assistance models on a task's shipped dataset: columns, metadata, held-out RMSE.

The models read the leader signal ``cfg.input_feature`` and predict the follower signal
``cfg.output_feature`` (by default both from ``action``: the leader's commanded target and the
follower's commanded target), every target component except ``cfg.skip_components`` (the tools'
roll). Their ``metadata`` uses the keys of ``it2pf-train`` checkpoints
(:mod:`torch_it2pf.training.trainer`), so :class:`~torch_it2pf.assist.signals.SignalMap` and the
export read them alike.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from torch_it2pf.assist.data import load_columns
from torch_it2pf.assist.experiment_config import ExperimentConfig, TaskData
from torch_it2pf.metadata import Bounds, ModelMetadata, write_metadata
from torch_it2pf.metrics import rmse_per_axis
from torch_it2pf.registry import make_model
from torch_it2pf.sim import CONTROL_DT, make_env

__all__ = [
    "fit_task_model",
    "held_out_rmse",
    "load_task_episodes",
    "selection_spec",
    "task_columns",
]


def selection_spec(key: str, names: list[str]) -> str:
    """``key[name,...]``, a :mod:`torch_it2pf.data.selection` spec."""
    return f"{key}[{','.join(names)}]"


def task_columns(cfg: ExperimentConfig, task: str) -> dict:
    """Feature keys and element names of the model's inputs and outputs for ``task``."""
    names = make_env(task, 0).target_names
    keep = {r: [c for c in names[r] if c not in cfg.skip_components] for r in names}

    def signal(key: str, role: str) -> tuple[str, list[str]]:
        return (key, [f"{role}_{c}" for c in keep[role]] if key == "action" else keep[role])

    return {
        "input": signal(cfg.input_feature, "leader"),
        "output": signal(cfg.output_feature, "follower"),
        "command": signal("action", "follower"),
    }


def held_out_rmse(model, xs: list[np.ndarray], ys: list[np.ndarray]) -> list[float]:
    """Per-output RMSE of causal (streaming-equivalent) predictions over whole episodes."""
    preds = []
    for x in xs:
        preds.append(model.predict(x, CONTROL_DT, causal=True).double().numpy())
    return rmse_per_axis(np.concatenate(ys), np.concatenate(preds)).tolist()


def fit_task_model(
    name: str, overrides: dict, data: TaskData, cols: dict, episodes: dict[str, list[np.ndarray]]
) -> object:
    """Fit registry model ``name`` on the training episodes; its metadata says what it reads."""
    x, y = episodes["x_train"], episodes["y_train"]
    index = np.concatenate([np.full(len(a), i) for i, a in enumerate(x)])
    params = {"progress": False, **overrides}
    model = make_model(name, **params).fit(np.concatenate(x), np.concatenate(y), CONTROL_DT, index)
    x_all, y_all = np.concatenate(x), np.concatenate(y)
    model.metadata = write_metadata(
        ModelMetadata(
            model_name=name,
            input_features=(cols["input"][0],),
            output_features=(cols["output"][0],),
            input_spec=(selection_spec(*cols["input"]),),
            output_spec=(selection_spec(*cols["output"]),),
            input_names=tuple(cols["input"][1]),
            output_names=tuple(cols["output"][1]),
            fps=round(1 / CONTROL_DT),
            dt=CONTROL_DT,
            dataset={"root": str(Path(data.dataset).resolve()), "repo_id": data.repo_id},
            train_episodes=tuple(data.train_episodes),
            test_episodes=tuple(data.test_episodes),
            input_bounds=Bounds.of_columns(x_all),
            workspace_bounds=Bounds.of_columns(y_all),
        )
    )
    return model


def load_task_episodes(cfg: ExperimentConfig, task: str) -> dict[str, list[np.ndarray]]:
    """``x_train``, ``y_train``, ``x_test``, ``y_test`` (model inputs and outputs) and
    ``c_test`` (the follower's commanded target) of ``task``, one array per episode."""
    data, cols = cfg.tasks[task], task_columns(cfg, task)
    parts = (("train", data.train_episodes), ("test", data.test_episodes))
    out = {
        f"{v}_{part}": load_columns(data.dataset, selection_spec(*cols[k]), eps, data.repo_id)
        for v, k in (("x", "input"), ("y", "output"))
        for part, eps in parts
    }
    out["c_test"] = load_columns(
        data.dataset, selection_spec(*cols["command"]), data.test_episodes, data.repo_id
    )
    return out
