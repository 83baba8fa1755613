"""Differentiable critical speeds, sweeps and gradient-based tuning."""

from ._critical import (
    CriticalSpeeds as CriticalSpeeds,
    FoldGuess as FoldGuess,
    HopfGuess as HopfGuess,
    Problem as Problem,
    critical_speeds as critical_speeds,
    linear_critical_speed as linear_critical_speed,
    nonlinear_critical_speed as nonlinear_critical_speed,
)
from ._implicit import implicit_root as implicit_root
from ._tune import TuneResult as TuneResult, tune as tune
