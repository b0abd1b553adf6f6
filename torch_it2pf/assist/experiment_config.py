"""Configuration of the assistance experiment (:mod:`torch_it2pf.assist.experiment`), from JSON.

Example (``trainers/assist/experiment.json`` is the one behind the shipped tables)::

    {"seeds": {"first": 1000, "count": 20},
     "input_feature": "action",
     "models": {"gp_it2pfl": {"n_rules": 8}, "neural_network": {}, "gp_regression": {}},
     "select": {"gp_it2pfl": [{"n_rules": 4}, {"n_rules": 8}]},
     "without_safety": ["gp_it2pfl"],
     "safety": {"max_speed": 1.0},
     "tasks": {"ball": {"dataset": "datasets/hand_foot_ball", "recording_seed": 0,
                        "train_episodes": [0, 1, 2, 3], "test_episodes": [4]}}}

Closed-loop episode ``i`` uses a fresh environment and operator both seeded ``seeds[i]``. A
dataset recorded with ``it2pf-record --seed S`` holds the first resets of the stream seeded ``S``,
so the only seed whose episodes coincide with recorded ones is ``S`` itself: it is refused.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from torch_it2pf.assist.safety import SafetyConfig
from torch_it2pf.assist.signals import INPUT_SOURCES, OUTPUT_KEYS
from torch_it2pf.registry import MODEL_NAMES
from torch_it2pf.sim import TASKS

__all__ = ["ExperimentConfig", "TaskData"]


@dataclass(frozen=True)
class TaskData:
    """The shipped dataset of one task and its split by episode.

    Attributes:
        dataset: LeRobot dataset directory.
        recording_seed: ``--seed`` it was recorded with (read its card).
        train_episodes, test_episodes: disjoint, non-empty episode lists.
        repo_id: LeRobot repo id (a label offline).
    """

    dataset: str
    recording_seed: int
    train_episodes: tuple[int, ...]
    test_episodes: tuple[int, ...]
    repo_id: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "train_episodes", tuple(int(e) for e in self.train_episodes))
        object.__setattr__(self, "test_episodes", tuple(int(e) for e in self.test_episodes))
        if not self.train_episodes or not self.test_episodes:
            raise ValueError(f"{self.dataset}: train_episodes and test_episodes must not be empty")
        overlap = sorted(set(self.train_episodes) & set(self.test_episodes))
        if overlap:
            raise ValueError(f"{self.dataset}: episodes {overlap} are both train and test")


@dataclass(frozen=True)
class ExperimentConfig:
    """Everything the experiment varies (see the module docstring).

    Attributes:
        tasks: task name -> :class:`TaskData`.
        seeds: closed-loop seeds (at least one; none a recording seed).
        input_feature: the leader signal, a key of ``INPUT_SOURCES``.
        output_feature: the follower signal the models predict, ``action`` (the commanded
            target) or ``observation.follower_ee`` (the reached pose).
        models: registry name -> config overrides.
        select: registry name -> candidate overrides, the best on held-out episodes is kept.
        without_safety: models also run with the safety layer off.
        safety: safety-layer thresholds.
        skip_components: target components no model reads or predicts (``roll``).
        work_dir: checkpoints and per-task JSON.
        results: path stem of the tables (``.md`` and ``.json`` are added).
        frames_dir: where to write one frame strip per task (GP-IT2PFL, first seed), or "".
    """

    tasks: dict[str, TaskData]
    seeds: tuple[int, ...]
    input_feature: str = "action"
    output_feature: str = "action"
    models: dict[str, dict] = field(default_factory=lambda: {"gp_it2pfl": {}})
    select: dict[str, list[dict]] = field(default_factory=dict)
    without_safety: tuple[str, ...] = ()
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    skip_components: tuple[str, ...] = ("roll",)
    work_dir: str = "outputs/assist"
    results: str = "trainers/assist/results"
    frames_dir: str = ""

    def __post_init__(self) -> None:
        unknown = sorted(set(self.tasks) - set(TASKS))
        if unknown or not self.tasks:
            raise ValueError(
                f"tasks must be a non-empty subset of {list(TASKS)}, got {sorted(self.tasks)}"
            )
        if not self.seeds:
            raise ValueError("seeds must not be empty")
        for name, data in self.tasks.items():
            if data.recording_seed in self.seeds:
                raise ValueError(
                    f"seed {data.recording_seed} recorded the {name} dataset; "
                    "closed-loop seeds must differ from recording seeds"
                )
        if self.input_feature not in INPUT_SOURCES:
            raise ValueError(
                f"input_feature must be one of {list(INPUT_SOURCES)}, got {self.input_feature!r}"
            )
        if self.output_feature not in OUTPUT_KEYS:
            raise ValueError(
                f"output_feature must be one of {list(OUTPUT_KEYS)}, got {self.output_feature!r}"
            )
        for group in (self.models, self.select, dict.fromkeys(self.without_safety)):
            bad = sorted(set(group) - set(MODEL_NAMES))
            if bad:
                raise ValueError(f"unknown models {bad}; valid: {list(MODEL_NAMES)}")
        missing = sorted((set(self.select) | set(self.without_safety)) - set(self.models))
        if missing:
            raise ValueError(
                f"models {missing} are selected or run without safety but not listed in models"
            )

    @classmethod
    def from_json(cls, path: str | Path) -> ExperimentConfig:
        """Read a config file; ``seeds`` is a list or ``{"first": s, "count": n}``."""
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"config {path} does not exist")
        raw = json.loads(path.read_text())
        seeds = raw.pop("seeds", None)
        if isinstance(seeds, dict):
            seeds = range(int(seeds["first"]), int(seeds["first"]) + int(seeds["count"]))
        try:
            tasks = {k: TaskData(**v) for k, v in raw.pop("tasks", {}).items()}
            return cls(
                tasks=tasks,
                seeds=tuple(int(s) for s in seeds or ()),
                safety=SafetyConfig(**raw.pop("safety", {})),
                without_safety=tuple(raw.pop("without_safety", ())),
                skip_components=tuple(raw.pop("skip_components", ("roll",))),
                **raw,
            )
        except TypeError as err:
            raise ValueError(f"config {path}: {err}") from err

    def check_tasks(self, tasks: list[str] | None) -> list[str]:
        """``tasks`` (default: all of the config's), each checked to be in the config."""
        tasks = list(self.tasks) if not tasks else tasks
        bad = [t for t in tasks if t not in self.tasks]
        if bad:
            raise ValueError(f"tasks {bad} are not in the config; it has {list(self.tasks)}")
        return tasks
