"""Parameter sweeps: vmap, chunking, sharding, checkpoints."""

from ._sweep import SweepResult as SweepResult, sweep as sweep
