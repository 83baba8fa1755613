"""Periodic orbits: integration (`Flow`), Poincare sections, shooting, `find_cycle`."""

from ._flow import Flow as Flow
from ._root_finder import (
    StageChord as StageChord,
    implicit_solver as implicit_solver,
    stage_root_finder as stage_root_finder,
)
