"""Parameter sweeps: vmap, chunking, sharding, checkpoints."""

from ._sweep import SweepResult as SweepResult
from ._sweep import sweep as sweep
