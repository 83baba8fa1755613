"""Step-length rules for predictor-corrector continuation."""

import equinox as eqx
import jax.numpy as jnp

from .._custom_types import Array


class NewtonCountStepSize(eqx.Module):
    """Adapt the arclength step from the number of corrector iterations.

    A step that converged in fewer iterations than `target` grows the next step (by at most
    `grow`); a slow one shrinks it; a failed correction halves it (`shrink`) and the step is
    retried from the same point. This is the rule of Seydel (2010, sec. 4.6) and of
    BifurcationKit's default.

    **Arguments:**

    - `ds`: initial step length (in the weighted arclength norm of the algorithm).
    - `ds_min`: the run stops with `RESULTS.min_step_reached` when a failure would push the
      step below this.
    - `ds_max`: upper bound on the step length.
    - `target`: the number of Newton iterations regarded as ideal.
    - `grow`: the largest growth factor per step.
    - `shrink`: the factor applied after a failed correction.
    """

    ds: float = 0.05
    ds_min: float = 1e-6
    ds_max: float = 0.5
    target: int = 5
    grow: float = 1.5
    shrink: float = 0.5

    def __check_init__(self):
        if not (0 < self.ds_min <= self.ds <= self.ds_max):
            raise ValueError(
                f"need 0 < ds_min <= ds <= ds_max, got ds_min={self.ds_min}, ds={self.ds}, "
                f"ds_max={self.ds_max}"
            )
        if not (0 < self.shrink < 1 < self.grow):
            raise ValueError("need 0 < shrink < 1 < grow")
        if self.target < 1:
            raise ValueError("target must be a positive number of iterations")

    def adapt(self, ds: Array, ok: Array, num_iters: Array) -> Array:
        """Next signed step length after a correction that took `num_iters` iterations."""
        n = jnp.maximum(num_iters, 1).astype(ds.dtype)
        factor_ok = jnp.clip(self.target / n, 1.0 / self.grow, self.grow)
        factor = jnp.where(ok, factor_ok, self.shrink)
        mag = jnp.minimum(jnp.abs(ds) * factor, self.ds_max)
        return jnp.sign(ds) * mag
