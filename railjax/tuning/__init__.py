"""Differentiable critical speeds, sweeps and gradient-based tuning."""

from ._critical import CriticalSpeeds as CriticalSpeeds
from ._critical import FoldGuess as FoldGuess
from ._critical import HopfGuess as HopfGuess
from ._critical import Problem as Problem
from ._critical import WarmStartedSpeed as WarmStartedSpeed
from ._critical import critical_speeds as critical_speeds
from ._critical import linear_critical_speed as linear_critical_speed
from ._critical import nonlinear_critical_speed as nonlinear_critical_speed
from ._critical import warm_linear_critical_speed as warm_linear_critical_speed
from ._critical import warm_nonlinear_critical_speed as warm_nonlinear_critical_speed
from ._implicit import implicit_root as implicit_root
from ._tune import TuneResult as TuneResult
from ._tune import tune as tune
