"""Railway-free continuation core: PALC, drivers, special points, equilibria."""

from ._branch import (
    EquilibriumBranch as EquilibriumBranch,
    SpecialPoint as SpecialPoint,
    SpecialPoints as SpecialPoints,
)
from ._driver import (
    RawBranch as RawBranch,
    continuation as continuation,
    continuation_scan as continuation_scan,
)
from ._equilibria import (
    continue_equilibria as continue_equilibria,
    continue_equilibria_scan as continue_equilibria_scan,
)
from ._hopf import first_lyapunov as first_lyapunov, locate_hopf as locate_hopf
from ._locate import (
    Located as Located,
    locate_branch_point as locate_branch_point,
    locate_fold as locate_fold,
)
from ._palc import PALC as PALC, ContinuationState as ContinuationState
from ._problem import (
    AbstractContinuationProblem as AbstractContinuationProblem,
    EquilibriumProblem as EquilibriumProblem,
    get_param as get_param,
    set_param as set_param,
)
from ._stepsize import NewtonCountStepSize as NewtonCountStepSize
