"""torch-it2pf: differentiable GP interval type-2 polynomial fuzzy models (GP-IT2PFL) in PyTorch.

The model of Wang et al., "Learning to Assist Bimanual Teleoperation using Interval Type-2
Polynomial Fuzzy Inference": :class:`GPIT2PFL` and its :class:`GPIT2PFLConfig`, with the pieces
it is built from in subpackages (``clustering``, ``filtering``, ``polynomial``, ``optim``,
``membership``, ``type_reduction``), the Table I baselines in ``baselines``, MuJoCo scenes in
``sim`` and LeRobot dataset I/O in ``data``.
"""

from torch_it2pf.membership import GPMembership
from torch_it2pf.models import GPIT2PFL, GPIT2PFLConfig, Prediction
from torch_it2pf.polynomial import PolynomialRegressor, polynomial_operator, polynomial_regressor
from torch_it2pf.protocol import Regressor
from torch_it2pf.registry import MODEL_NAMES, load_model, make_model
from torch_it2pf.type_reduction import TypeReducer, crisp_output, karnik_mendel

__version__ = "0.1.0"

__all__ = [
    "GPIT2PFL",
    "GPIT2PFLConfig",
    "GPMembership",
    "MODEL_NAMES",
    "PolynomialRegressor",
    "Prediction",
    "Regressor",
    "TypeReducer",
    "crisp_output",
    "karnik_mendel",
    "load_model",
    "make_model",
    "polynomial_operator",
    "polynomial_regressor",
]
