"""The paper's neural-network baseline (Table I).

Section III-B: 2 hidden layers of 40 ``tanh`` and 20 ReLU units, an output layer with MATLAB's
``logsig`` activation (the logistic sigmoid, not log-sigmoid), weights initialised after Glorot and
Bengio (Xavier uniform, zero biases). Inputs are z-scored. A sigmoid output needs targets inside
(0, 1), so each target column is min-max scaled to ``target_range`` (default [0.05, 0.95]) and
unscaled on predict. The margin matters: a target of exactly 0 or 1 is reached only at an infinite
pre-activation, so the extreme training samples would keep pushing the last layer into saturation,
where its gradient vanishes; and a held-out episode that goes slightly beyond the training range
(5.6 % of the range either side with the default) can still be represented.

Training minimises the MSE on the scaled targets with Adam (mini-batches) or full-batch L-BFGS,
with early stopping on a validation split: whole episodes when there are enough, else the final
``validation_fraction`` of every episode (random samples from one trajectory would be nearly copies
of training samples, and would not stop anything early). The best validation weights are restored.
"""

from __future__ import annotations

import copy
import dataclasses
import math

import torch
from torch import Tensor, nn
from torch.nn.utils import skip_init
from tqdm.auto import tqdm

from ._base import BaseRegressor, RegressorConfig

__all__ = ["NeuralNetworkConfig", "NeuralNetworkRegressor", "validation_split"]

_OPTIMIZERS = ("adam", "lbfgs")


@dataclasses.dataclass
class NeuralNetworkConfig(RegressorConfig):
    """Config of :class:`NeuralNetworkRegressor` (plus the fields of ``RegressorConfig``).

    Attributes:
        hidden_sizes: units of the tanh and the ReLU hidden layer (paper: 40, 20).
        optimizer: ``"adam"`` or ``"lbfgs"`` (full batch; ``batch_size`` is then unused).
        learning_rate: step size (L-BFGS: initial step of its line search).
        max_epochs: passes over the training data (L-BFGS: outer steps of ``lbfgs_max_iter``).
        batch_size: Adam mini-batch size.
        lbfgs_max_iter: inner iterations per L-BFGS step.
        weight_decay: Adam L2 penalty.
        validation_fraction: share held out for early stopping, in [0, 0.5); 0 disables it.
        patience: epochs without a better validation loss before stopping.
        target_range: the interval the targets are min-max scaled to, inside [0, 1].
    """

    hidden_sizes: tuple[int, int] = (40, 20)
    optimizer: str = "adam"
    learning_rate: float = 5e-3
    max_epochs: int = 400
    batch_size: int = 128
    lbfgs_max_iter: int = 20
    weight_decay: float = 0.0
    validation_fraction: float = 0.2
    patience: int = 30
    target_range: tuple[float, float] = (0.05, 0.95)

    def __post_init__(self) -> None:
        super().__post_init__()
        self.hidden_sizes = tuple(int(h) for h in self.hidden_sizes)
        self.target_range = tuple(float(v) for v in self.target_range)
        if len(self.hidden_sizes) != 2 or min(self.hidden_sizes) < 1:
            raise ValueError(f"hidden_sizes must be two positive ints, got {self.hidden_sizes}")
        if self.optimizer not in _OPTIMIZERS:
            raise ValueError(
                f"optimizer must be one of {list(_OPTIMIZERS)}, got {self.optimizer!r}"
            )
        for name in ("max_epochs", "batch_size", "lbfgs_max_iter", "patience"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not (self.learning_rate > 0 and math.isfinite(self.learning_rate)):
            raise ValueError(f"learning_rate must be positive, got {self.learning_rate}")
        if not self.weight_decay >= 0:
            raise ValueError(f"weight_decay must be >= 0, got {self.weight_decay}")
        if not 0 <= self.validation_fraction < 0.5:
            raise ValueError(
                f"validation_fraction must be in [0, 0.5), got {self.validation_fraction}"
            )
        bounds = self.target_range
        if len(bounds) != 2 or not 0 <= bounds[0] < bounds[1] <= 1:
            raise ValueError(
                f"target_range must satisfy 0 <= low < high <= 1, got {self.target_range}"
            )


def validation_split(
    episode_index: Tensor, fraction: float, generator: torch.Generator
) -> tuple[Tensor, Tensor]:
    """Splits sample indices into ``(train, validation)`` for early stopping.

    Holds out ``round(fraction * n_episodes)`` random whole episodes if that is at least one and
    leaves one for training; otherwise the last ``ceil(fraction * length)`` samples of each episode.
    :class:`NeuralNetworkRegressor` calls it first with ``Generator().manual_seed(config.seed)``.

    Args:
        episode_index: ``(N,)`` contiguous int episode ids.
        fraction: share to hold out; 0 gives an empty validation set.
        generator: seeded generator choosing the episodes.
    """
    episodes = torch.unique_consecutive(episode_index)
    n_val = round(fraction * episodes.numel())
    if fraction == 0:
        held = torch.zeros_like(episode_index, dtype=torch.bool)
    elif 1 <= n_val < episodes.numel():
        chosen = episodes[torch.randperm(episodes.numel(), generator=generator)[:n_val]]
        held = torch.isin(episode_index, chosen)
    else:
        held = torch.zeros_like(episode_index, dtype=torch.bool)
        for episode in episodes:
            rows = (episode_index == episode).nonzero().flatten()
            held[rows[rows.numel() - math.ceil(fraction * rows.numel()) :]] = True
    return (~held).nonzero().flatten(), held.nonzero().flatten()


class NeuralNetworkRegressor(BaseRegressor):
    """Feed-forward network baseline: ``x -> tanh(40) -> ReLU(20) -> logsig(p)``.

    Shapes: ``fit(x (N, n), y (N, p), dt, episode_index (N,))``, ``predict(x (N, n)) -> (N, p)``.
    ``history_`` holds the training and validation losses of the last fit.
    """

    kind = "neural_network"
    config_class = NeuralNetworkConfig

    def _build(self, n_features: int, n_outputs: int, extra: dict) -> None:
        h1, h2 = self.config.hidden_sizes

        def linear(n_in: int, n_out: int) -> nn.Linear:  # values come from fit or load
            return skip_init(nn.Linear, n_in, n_out, dtype=self.dtype_)

        self.network = nn.Sequential(
            linear(n_features, h1),
            nn.Tanh(),
            linear(h1, h2),
            nn.ReLU(),
            linear(h2, n_outputs),
            nn.Sigmoid(),
        )
        self.register_buffer("target_min", torch.zeros(n_outputs, dtype=self.dtype_))
        self.register_buffer("target_span", torch.ones(n_outputs, dtype=self.dtype_))

    def _fit_scaled(self, z: Tensor, y: Tensor, episode_index: Tensor) -> None:
        cfg = self.config
        generator = torch.Generator().manual_seed(cfg.seed)
        train, val = validation_split(episode_index, cfg.validation_fraction, generator)
        for layer in self.network:
            if isinstance(layer, nn.Linear):
                nn.init.xavier_uniform_(layer.weight, generator=generator)
                nn.init.zeros_(layer.bias)
        span = y.amax(dim=0) - y.amin(dim=0)
        self.target_min.copy_(y.amin(dim=0))
        self.target_span.copy_(torch.where(span > 0, span, torch.ones_like(span)))
        lo, hi = cfg.target_range
        target = lo + (hi - lo) * (y - self.target_min) / self.target_span
        z_train, t_train = z[train], target[train]
        params = list(self.network.parameters())
        if cfg.optimizer == "adam":
            optimizer = torch.optim.Adam(
                params, lr=cfg.learning_rate, weight_decay=cfg.weight_decay
            )
        else:
            optimizer = torch.optim.LBFGS(
                params,
                lr=cfg.learning_rate,
                max_iter=cfg.lbfgs_max_iter,
                history_size=50,
                line_search_fn="strong_wolfe",
            )

        def closure() -> Tensor:
            optimizer.zero_grad()
            loss = nn.functional.mse_loss(self.network(z_train), t_train)
            loss.backward()
            return loss

        self.network.train()
        self.history_ = {"train_loss": [], "val_loss": [], "best_epoch": -1}
        best, best_state, waited = math.inf, None, 0
        for epoch in tqdm(range(cfg.max_epochs), desc="NN fit", disable=not cfg.progress):
            if cfg.optimizer == "adam":
                order = torch.randperm(train.numel(), generator=generator)
                for rows in order.split(cfg.batch_size):
                    optimizer.zero_grad()
                    nn.functional.mse_loss(self.network(z_train[rows]), t_train[rows]).backward()
                    optimizer.step()
            else:
                optimizer.step(closure)
            with torch.no_grad():
                self.history_["train_loss"].append(
                    nn.functional.mse_loss(self.network(z_train), t_train).item()
                )
                if val.numel() == 0:
                    continue
                val_loss = nn.functional.mse_loss(self.network(z[val]), target[val]).item()
            self.history_["val_loss"].append(val_loss)
            if val_loss < best:
                best, waited = val_loss, 0
                best_state = copy.deepcopy(self.network.state_dict())
                self.history_["best_epoch"] = epoch
            else:
                waited += 1
                if waited >= cfg.patience:
                    break
        if best_state is not None:
            self.network.load_state_dict(best_state)
        self.network.eval()

    def _predict_scaled(self, z: Tensor) -> Tensor:
        lo, hi = self.config.target_range
        return self.target_min + (self.network(z) - lo) * self.target_span / (hi - lo)
