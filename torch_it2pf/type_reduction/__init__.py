"""Centre-of-sets type reduction for interval type-2 fuzzy systems (paper eq 21-23).

:func:`karnik_mendel` is the validated functional entry point, :class:`TypeReducer` the module; the
``reduce_*`` cores skip validation and compile with ``torch.jit.script`` (for exported models).
"""

from .ekm import reduce_ekm
from .exact import reduce_exact
from .functional import TYPE_REDUCTION_METHODS, crisp_output, karnik_mendel, type_reduce
from .km import reduce_km
from .module import TypeReducer
from .soft import reduce_soft

__all__ = [
    "TYPE_REDUCTION_METHODS",
    "TypeReducer",
    "crisp_output",
    "karnik_mendel",
    "reduce_ekm",
    "reduce_exact",
    "reduce_km",
    "reduce_soft",
    "type_reduce",
]
