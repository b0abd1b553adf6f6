"""Validated config dataclasses of ``it2pf-train``, ``it2pf-eval`` and ``it2pf-tune``.

Each nests the same pieces: where the data is (:class:`DatasetConfig`), what to learn
(``input`` / ``output`` selection specs, :mod:`torch_it2pf.data.selection`), optional derived
forward-kinematics features (:class:`ForwardKinematicsConfig`), how to split
(:class:`SplitConfig`) and which model (:class:`ModelConfig`). They are built from a config file
plus dotted command-line overrides by :mod:`torch_it2pf.training.overrides`; ``__post_init__``
checks every field, so a bad value fails before any data is read.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field

import yaml

from torch_it2pf.data.clock import DEFAULT_ANCHOR, DEFAULT_CAP, DEFAULT_RADIUS
from torch_it2pf.data.context import DEFAULT_REST_TOLERANCE, DEFAULT_REST_WINDOW
from torch_it2pf.data.selection import split_specs
from torch_it2pf.parallel import RayConfig

__all__ = [
    "ContextConfig",
    "DataConfig",
    "DatasetConfig",
    "EvalConfig",
    "ForwardKinematicsConfig",
    "FrameConfig",
    "ModelConfig",
    "SelectConfig",
    "SplitConfig",
    "TrainConfig",
    "TuneConfig",
    "config_to_dict",
    "require_data",
]


@dataclass
class DatasetConfig:
    """A LeRobot dataset on disk: ``root`` directory and optional ``repo_id`` label."""

    root: str = ""
    repo_id: str | None = None


@dataclass
class ForwardKinematicsConfig:
    """A derived end-effector position feature (:mod:`torch_it2pf.data.derived`).

    Attributes:
        model: MJCF (.xml) or URDF (.urdf) file.
        joints: selection spec of the joint columns, e.g. ``observation.state[0:7]``.
        end_link: link, body or site where the chain ends.
    """

    model: str = ""
    joints: str = ""
    end_link: str = "ee"

    def __post_init__(self) -> None:
        if not self.model or not self.joints:
            raise ValueError(
                "a derived feature needs model (an MJCF/URDF path) and joints (e.g. "
                f"'observation.state[0:7]'), got model={self.model!r}, "
                f"joints={self.joints!r}"
            )


@dataclass
class ContextConfig:
    """A per-episode context feature ``context.NAME`` (:mod:`torch_it2pf.data.context`).

    Attributes:
        source: selection spec of one recorded feature, e.g. ``observation.object_pose[x,y]``.
        at: when it is read: ``start`` (the episode's first frame, then held) or ``rest`` (the
            last time the source stood still, e.g. where an object was last put down).
        rest_window: ``rest``: frames per stillness test (even).
        rest_tolerance: ``rest``: largest difference of the two half-window means (source units).
    """

    source: str = ""
    at: str = "start"
    rest_window: int = DEFAULT_REST_WINDOW
    rest_tolerance: float = DEFAULT_REST_TOLERANCE

    def __post_init__(self) -> None:
        if not self.source:
            raise ValueError(
                "a context feature needs source, e.g. --context.object_start.source"
                " 'observation.object_pose[x,y]'"
            )


@dataclass
class ClockConfig:
    """A phase clock ``clock.NAME`` (:mod:`torch_it2pf.data.clock`).

    Attributes:
        kind: ``elapsed`` (seconds since the episode's start) or ``dwell`` (seconds the source
            has stayed within ``radius`` of where it came to rest).
        source: ``dwell`` only: the limb's position, e.g. ``action[leader_x,leader_y,leader_z]``.
        radius: ``dwell``'s rest radius in the source's units.
        cap: the clock's largest value, seconds.
        anchor: ``dwell``'s rest anchor: ``mean`` (of the rest's samples, so tremor averages
            out) or ``first`` (the rest's first sample, as before the option).
    """

    kind: str = ""
    source: str = ""
    radius: float = DEFAULT_RADIUS
    cap: float = DEFAULT_CAP
    anchor: str = DEFAULT_ANCHOR

    def __post_init__(self) -> None:
        if not self.kind:
            raise ValueError(
                "a clock needs kind (elapsed or dwell), e.g. --clocks.wait.kind dwell "
                "--clocks.wait.source 'action[leader_x,leader_y,leader_z]'"
            )


@dataclass
class FrameConfig:
    """A task frame (:mod:`torch_it2pf.data.context`): ``input`` / ``output`` elements minus
    ``origin``, one per origin element, in its order.

    Attributes:
        origin: selection spec(s) of the origin, e.g. context.object_start[x,y] or a live input.
        input: input elements learnt relative to the origin, e.g. action[leader_x,leader_y].
        output: output elements predicted relative to it (the loop adds the origin back).
        smoothing_s: time constant (s) of a causal low-pass on the origin, the same in training
            and in the loop (0: off); against a live origin's jitter in the composed command.
    """

    origin: list[str] = field(default_factory=list)
    input: list[str] = field(default_factory=list)
    output: list[str] = field(default_factory=list)
    smoothing_s: float = 0.0

    def __post_init__(self) -> None:
        self.origin = split_specs(self.origin) if self.origin else []
        self.input = split_specs(self.input) if self.input else []
        self.output = split_specs(self.output) if self.output else []
        if not self.origin or not (self.input or self.output):
            raise ValueError(
                "a frame needs origin and input and/or output, e.g. "
                "--frames.object.origin 'context.object_start[x,y]' "
                "--frames.object.output 'action[follower_x,follower_y]'"
            )


@dataclass
class SplitConfig:
    """Episode split (:func:`torch_it2pf.data.splits.split_dataset`): fractions or lists."""

    test: float = 0.2
    val: float = 0.0
    seed: int = 0
    train_episodes: list[int] | None = None
    val_episodes: list[int] | None = None
    test_episodes: list[int] | None = None
    gap_s: float = 3.0

    def __post_init__(self) -> None:
        for name in ("test", "val"):
            if not 0.0 <= getattr(self, name) < 1.0:
                raise ValueError(
                    f"split.{name} must be a fraction in [0, 1), got {getattr(self, name)}"
                )
        if self.test + self.val >= 1.0:
            raise ValueError(
                f"empty split: split.test + split.val = {self.test + self.val} "
                "leaves nothing to train on; make their sum < 1"
            )
        if self.gap_s < 0:
            raise ValueError(f"split.gap_s must be >= 0, got {self.gap_s}")


@dataclass
class ModelConfig:
    """A registry model by ``name`` with config-field overrides ``params``
    (``--model.name gp_it2pfl --model.n_rules 4``)."""

    name: str = "gp_it2pfl"
    params: dict = field(default_factory=dict)


@dataclass
class SelectConfig:
    """Candidates and folds of :func:`select_model`.

    Attributes:
        candidates: label -> model field overrides (``{}`` is the spec as given).
        folds: at most this many leave-one-training-episode-out folds.
        validation: with one training episode, the fraction of its frames validated on.
        gap_s: gap in s before a time split's validation frames.
        seed: which training episodes are held out when there are more than ``folds``.
    """

    candidates: dict[str, dict] = field(default_factory=dict)
    folds: int = 4
    validation: float = 0.25
    gap_s: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        if isinstance(self.candidates, str):  # --select.candidates '{"4 rules": {"n_rules": 4}}'
            try:
                self.candidates = json.loads(self.candidates)
            except json.JSONDecodeError as err:
                raise ValueError(f"select.candidates is not JSON: {err}") from err
        if not isinstance(self.candidates, dict):
            raise ValueError("select.candidates must map labels to dicts of model fields")
        if self.folds < 1:
            raise ValueError(f"select.folds must be >= 1, got {self.folds}")
        if not 0.0 < self.validation < 1.0:
            raise ValueError(f"select.validation must be in (0, 1), got {self.validation}")
        bad = [k for k, v in self.candidates.items() if not isinstance(v, dict)]
        if bad:
            raise ValueError(f"select.candidates {bad} must map to dicts of model fields")
        # dotted command-line values arrive as text: "4" -> 4, "null" -> None, "linear" stays
        self.candidates = {
            label: {k: yaml.safe_load(v) if isinstance(v, str) else v for k, v in fields.items()}
            for label, fields in self.candidates.items()
        }


@dataclass
class DataConfig:
    """Dataset, selections, derived features and split: what a run learns from."""

    dataset: DatasetConfig = field(default_factory=DatasetConfig)
    input: list[str] = field(default_factory=list)
    output: list[str] = field(default_factory=list)
    derived: dict[str, ForwardKinematicsConfig] = field(default_factory=dict)
    split: SplitConfig = field(default_factory=SplitConfig)
    #: per-episode context features, selectable as ``context.NAME`` (data/context.py)
    context: dict[str, ContextConfig] = field(default_factory=dict)
    #: named task frames: input / output columns relative to an origin (data/context.py)
    frames: dict[str, FrameConfig] = field(default_factory=dict)
    #: phase clocks, selectable as ``clock.NAME`` (data/clock.py)
    clocks: dict[str, ClockConfig] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.input = split_specs(self.input) if self.input else []
        self.output = split_specs(self.output) if self.output else []


@dataclass
class TrainConfig(DataConfig):
    """``it2pf-train``: fit one model and write checkpoint, resolved config, metrics, plots."""

    model: ModelConfig = field(default_factory=ModelConfig)
    output_dir: str = "outputs/train"
    #: replace an existing run in ``output_dir`` (it2pf-train refuses a non-empty one otherwise)
    overwrite: bool = False
    plots: bool = True
    progress: bool = True
    #: torch CPU threads of the console script (1: fastest for these small matrices, README)
    threads: int = 1
    #: choose among model candidates by validation inside the training part (selection.py)
    select: SelectConfig | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_threads(self.threads)
        require_data(self)


@dataclass
class EvalConfig(DataConfig):
    """``it2pf-eval``: checkpoints on a split part. Empty data fields default to the first
    checkpoint's recorded dataset, selections, derived features and split."""

    checkpoints: list[str] = field(default_factory=list)
    labels: list[str] | None = None
    split: SplitConfig | None = None
    part: str = "test"
    output_dir: str = "outputs/eval"
    plots: bool = True
    threads: int = 1

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_threads(self.threads)
        if not self.checkpoints:
            raise ValueError("give at least one checkpoint: --checkpoints DIR[,DIR...]")
        if self.labels is not None and len(self.labels) != len(self.checkpoints):
            raise ValueError(
                f"labels has {len(self.labels)} entries for {len(self.checkpoints)} checkpoints"
            )
        if self.part not in ("train", "val", "test"):
            raise ValueError(f"part must be train, val or test, got {self.part!r}")


@dataclass
class TuneConfig(DataConfig):
    """``it2pf-tune``: gradient tuning of a GP-IT2PFL checkpoint's hyperparameters on validation
    episodes carved from its training episodes (:mod:`torch_it2pf.training.tuner`).

    Attributes:
        checkpoint: the GP-IT2PFL checkpoint directory to tune.
        folds: cross-validation folds, each holding out one training episode (at most one per
            episode).
        fold_mean: ``geometric`` (default) or ``arithmetic`` mean of the folds' MSEs.
        validation: with one training episode, the fraction of its frames validated on.
        seed, gap_s: seed of the held-out episodes; gap in s before a time split's validation.
        steps, lr: Adam steps and learning rate on the raw hyperparameters.
        max_fit_samples: cap on each fold's unrolled RLS sequence (every k-th sample).
        temperature: initial soft type-reducer temperature (output z-score units) when the model
            uses another reducer.
        parameters: hyperparameters to tune (default all, see ``tuning.TUNABLE``).
        min_improvement: keep the tuned values only if they lower the folds' validation RMSE
            (H refitted on the full fold sequences) by at least this fraction; otherwise the
            untuned model is written, and the report says so.
        restarts: independent Adam runs, the first from the checkpoint's values, the others from
            them perturbed (seeded by ``seed``); the lowest validation objective wins.
        ray: where the restarts run (Ray tasks; a local Ray by default, ``--ray.off`` serially).
        threads: torch CPU threads of the console script.
    """

    checkpoint: str = ""
    split: SplitConfig | None = None
    folds: int = 4
    fold_mean: str = "geometric"
    validation: float = 0.25
    seed: int = 0
    gap_s: float = 3.0
    steps: int = 40
    lr: float = 0.05
    max_fit_samples: int = 1000
    temperature: float = 0.05
    parameters: list[str] | None = None
    min_improvement: float = 0.01
    restarts: int = 1
    ray: RayConfig = field(default_factory=RayConfig)
    output_dir: str = "outputs/tune"
    plots: bool = True
    progress: bool = True
    threads: int = 1

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_threads(self.threads)
        if not self.checkpoint:
            raise ValueError("give the checkpoint to tune: --checkpoint DIR")
        if self.fold_mean not in ("geometric", "arithmetic"):
            raise ValueError(f"fold_mean must be geometric or arithmetic, got {self.fold_mean!r}")
        if not 0.0 < self.validation < 1.0:
            raise ValueError(f"validation must be a fraction in (0, 1), got {self.validation}")
        for name in ("folds", "steps", "max_fit_samples", "restarts"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not 0.0 <= self.min_improvement < 1.0:
            raise ValueError(f"min_improvement must be in [0, 1), got {self.min_improvement}")
        for name in ("lr", "temperature"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")


def require_data(config: DataConfig) -> None:
    """Raises unless ``config`` names a dataset and its input and output selections."""
    if not config.dataset.root:
        raise ValueError("dataset.root is required: --dataset.root DIR (a LeRobot dataset)")
    if not config.input or not config.output:
        raise ValueError(
            "input and output selections are required, e.g. --input "
            "observation.leader_ee --output observation.follower_ee"
        )


def _check_threads(threads: int) -> None:
    if threads < 1:
        raise ValueError(f"threads must be >= 1, got {threads}")


def config_to_dict(config: object) -> dict:
    """JSON-friendly dict of a config dataclass (tuples become lists); a :class:`ModelConfig`
    becomes the flat ``{"name": ..., **params}`` that config files use."""
    return _plain(config)


def _plain(value: object) -> object:
    if isinstance(value, ModelConfig):
        return {"name": value.name, **_plain(value.params)}
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value
