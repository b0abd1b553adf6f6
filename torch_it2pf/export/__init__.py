"""TorchScript export of fitted models for deployment without torch-it2pf (``docs/deployment.md``).

:func:`export_model` / :func:`export_checkpoint` write a ``torch.jit.script`` module with batch
``forward``, streaming ``init_state``/``step`` (and, for the fuzzy models, ``forward_details``/
``step_details`` with the type-reduced interval and the firing bounds) plus metadata attributes.
"""

from .base import Predictor
from .baselines import GPRegressionPredictor, NeuralNetworkPredictor
from .exporter import EXPORTABLE, build_predictor, export_checkpoint, export_model, metadata_of
from .fuzzy import FuzzyPredictor

__all__ = [
    "EXPORTABLE",
    "FuzzyPredictor",
    "GPRegressionPredictor",
    "NeuralNetworkPredictor",
    "Predictor",
    "build_predictor",
    "export_checkpoint",
    "export_model",
    "metadata_of",
]
