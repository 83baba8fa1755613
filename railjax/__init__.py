"""railjax: differentiable continuation and bifurcation analysis in JAX, for railway vehicles."""

from . import contact as contact
from ._misc import check_float64 as check_float64
from ._results import RESULTS as RESULTS
from .continuation._problem import (
    AbstractContinuationProblem as AbstractContinuationProblem,
    EquilibriumProblem as EquilibriumProblem,
)

__version__ = "0.1.0"
