"""The interface every exported predictor has: metadata attributes, batch and streaming calls.

A predictor is a plain ``nn.Module`` holding only tensors and TorchScript-compatible code, built
from a fitted model by :func:`torch_it2pf.export.build_predictor`; ``torch.jit.script`` compiles
it and ``torch.jit.save`` writes a file that ``torch.jit.load`` (Python) or ``torch::jit::load``
(C++) runs without torch-it2pf installed. Methods (shapes for ``n`` inputs, ``p`` outputs):

* ``forward(x (B, T, n)) -> (B, T, p)``: ``B`` independent sequences, derivatives causal and
  restarted at ``t = 0`` of each, equal to the eager ``predict(x[b], dt, causal=True)``;
* ``init_state(batch: int) -> state`` and ``step(x_t (B, n), state) -> (y_t (B, p), state)``:
  the streaming form of ``forward``, with the state a tuple of three tensors (their meaning
  depends on the model; a caller only passes them back in).

Attributes (readable from Python and C++ ``module.attr(name)``): ``model_name``,
``package_version``, ``torch_version`` (of the export), ``input_features``,
``output_features``, ``input_names``, ``output_names``, ``fps``, ``dt``, ``n_inputs``,
``n_outputs``, ``dtype_name``, ``bounds_source``, ``output_scaling`` and ``metadata_json``;
buffers ``input_mean``, ``input_std`` (z-score of the raw inputs, ``(n,)``), ``output_shift``,
``output_scale`` (``(p,)``: the prediction is ``output_shift + output_scale * u`` for the
model's normalised output ``u``, a z-score when ``output_scaling == "zscore"``, a [0, 1]
min-max value when ``"minmax"``), ``input_lower``, ``input_upper`` ``(n,)`` and
``workspace_lower``, ``workspace_upper`` ``(p,)`` (infinite where unknown).
"""

import inspect

import torch
from torch import Tensor, nn

from ._checks import check_sample, check_sequence, check_state
from ._metadata import ExportMetadata

__all__ = ["Predictor"]


class Predictor(nn.Module):
    """Base class of the exported predictors; see the module docstring.

    Args:
        meta: what the predictor records about its model and data.
        dt: the fitted sample time in s.
        input_mean, input_std: ``(n,)`` z-score statistics of the raw inputs.
        output_shift, output_scale: ``(p,)`` affine map from normalised to output units.
        output_scaling: ``"zscore"``, ``"minmax"`` or ``"none"``.
    """

    model_name: str
    package_version: str
    torch_version: str
    input_features: list[str]
    output_features: list[str]
    input_names: list[str]
    output_names: list[str]
    fps: float
    dt: float
    n_inputs: int
    n_outputs: int
    dtype_name: str
    bounds_source: str
    output_scaling: str
    metadata_json: str
    state_names: list[str]
    #: Attributes of a subclass that describe the model, kept by ``torch.jit.freeze``.
    METADATA_ATTRIBUTES = ()

    def __init_subclass__(cls, **kwargs: object) -> None:
        # TorchScript reads the attribute types from the first class in the MRO that has
        # annotations, so a subclass's own annotations would hide these: merge them.
        super().__init_subclass__(**kwargs)
        merged: dict[str, object] = {}
        for base in reversed(cls.__mro__):
            if issubclass(base, Predictor):
                merged.update(inspect.get_annotations(base))
        cls.__annotations__ = merged

    def __init__(
        self,
        meta: ExportMetadata,
        dt: float,
        input_mean: Tensor,
        input_std: Tensor,
        output_shift: Tensor,
        output_scale: Tensor,
        output_scaling: str,
    ) -> None:
        super().__init__()
        dtype = input_mean.dtype
        self.model_name = meta.model_name
        self.package_version = meta.package_version
        self.torch_version = torch.__version__
        self.input_features = list(meta.input_features)
        self.output_features = list(meta.output_features)
        self.input_names = list(meta.input_names)
        self.output_names = list(meta.output_names)
        self.fps = float(meta.fps)
        self.dt = float(dt)
        self.n_inputs = int(input_mean.shape[0])
        self.n_outputs = int(output_shift.shape[0])
        self.dtype_name = str(dtype).removeprefix("torch.")
        self.bounds_source = meta.bounds_source
        self.output_scaling = output_scaling
        self.metadata_json = meta.source_json
        self.state_names = ["s0", "s1", "s2"]
        buffers = {
            "input_mean": input_mean,
            "input_std": input_std,
            "output_shift": output_shift,
            "output_scale": output_scale,
            "input_lower": torch.tensor(meta.input_lower, dtype=dtype),
            "input_upper": torch.tensor(meta.input_upper, dtype=dtype),
            "workspace_lower": torch.tensor(meta.workspace_lower, dtype=dtype),
            "workspace_upper": torch.tensor(meta.workspace_upper, dtype=dtype),
        }
        for name, value in buffers.items():
            self.register_buffer(name, value.detach().clone().to(input_mean.device, dtype))

    def _state_shapes(self, batch: int) -> list[list[int]]:
        """Shapes of the three state tensors for ``batch`` streams."""
        raise NotImplementedError

    def _check_sequence(self, x: Tensor) -> None:
        check_sequence(x, self.n_inputs, self.input_mean.dtype)

    def _check_step(self, x_t: Tensor, state: tuple[Tensor, Tensor, Tensor]) -> None:
        check_sample(x_t, self.n_inputs, self.input_mean.dtype)
        check_state(
            [state[0], state[1], state[2]], self._state_shapes(x_t.size(0)), self.state_names
        )

    def _check_batch(self, batch: int) -> None:
        if batch < 1:
            raise ValueError(f"init_state needs batch >= 1, got {batch}")
