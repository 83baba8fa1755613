"""Stability: Floquet multipliers of periodic orbits (monodromy by forward-mode sensitivities)."""

from ._floquet import floquet_multipliers as floquet_multipliers
from ._floquet import is_stable as is_stable
from ._floquet import monodromy as monodromy
from ._floquet import nontrivial_multipliers as nontrivial_multipliers
from ._floquet import num_unstable as num_unstable
from ._floquet import trivial_multiplier_index as trivial_multiplier_index
