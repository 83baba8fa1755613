"""railjax: differentiable continuation and bifurcation analysis in JAX, for railway vehicles."""

from . import contact as contact
from . import mechanics as mechanics, vehicles as vehicles
from . import io as io, plotting as plotting
from ._kernels import (
    clear_kernel_store as clear_kernel_store,
    disable_kernel_store as disable_kernel_store,
    use_kernel_store as use_kernel_store,
)
from ._misc import check_float64 as check_float64
from ._results import RESULTS as RESULTS
from .continuation import (
    PALC as PALC,
    AbstractContinuationProblem as AbstractContinuationProblem,
    EquilibriumBranch as EquilibriumBranch,
    EquilibriumProblem as EquilibriumProblem,
    NewtonCountStepSize as NewtonCountStepSize,
    SpecialPoint as SpecialPoint,
    continuation as continuation,
    continuation_scan as continuation_scan,
    continue_equilibria as continue_equilibria,
    continue_equilibria_scan as continue_equilibria_scan,
)
from .periodic import (
    Cycle as Cycle,
    CycleProblem as CycleProblem,
    Flow as Flow,
    PoincareSection as PoincareSection,
    find_cycle as find_cycle,
)
from .periodic._cycle_branch import (
    CycleBranch as CycleBranch,
    CycleSpecialPoint as CycleSpecialPoint,
    continue_cycles as continue_cycles,
)

from .vehicles import simulate as simulate

from .tuning import (
    CriticalSpeeds as CriticalSpeeds,
    FoldGuess as FoldGuess,
    HopfGuess as HopfGuess,
    Problem as Problem,
    critical_speeds as critical_speeds,
    implicit_root as implicit_root,
    linear_critical_speed as linear_critical_speed,
    nonlinear_critical_speed as nonlinear_critical_speed,
    TuneResult as TuneResult,
    tune as tune,
)

from .sweeps import SweepResult as SweepResult, sweep as sweep

__version__ = "0.1.0"
