"""Periodic orbits: integration (`Flow`), Poincare sections, shooting, collocation,
`find_cycle`."""

from ._collocation import Collocation as Collocation
from ._collocation import CollocationProblem as CollocationProblem
from ._collocation import radau_tableau as radau_tableau
from ._cycle import Cycle as Cycle
from ._cycle import find_cycle as find_cycle
from ._cycle_branch import CycleBranch as CycleBranch
from ._cycle_branch import CycleSpecialPoint as CycleSpecialPoint
from ._cycle_branch import continue_cycles as continue_cycles
from ._cycle_fold_curve import CycleFoldCurve as CycleFoldCurve
from ._cycle_fold_curve import continue_cycle_folds as continue_cycle_folds
from ._flow import Flow as Flow
from ._root_finder import StageChord as StageChord
from ._root_finder import implicit_solver as implicit_solver
from ._root_finder import stage_root_finder as stage_root_finder
from ._section import Crossing as Crossing
from ._section import PoincareSection as PoincareSection
from ._section import first_return as first_return
from ._section import next_crossing as next_crossing
from ._sensitivity import JacobianSparsity as JacobianSparsity
from ._sensitivity import detect_sparsity as detect_sparsity
from ._sensitivity import variational_flow as variational_flow
from ._shooting import CycleProblem as CycleProblem
from ._shooting import monodromy_from_jacobian as monodromy_from_jacobian
from ._shooting import orbit_amplitude as orbit_amplitude
from ._shooting import shooting_residual as shooting_residual
