"""Flange contact as a smoothed dead-band spring (the classical single-wheelset flange model)."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._misc import is_tracer, soft_deadband


class FlangeContact(eqx.Module):
    """Lateral flange force as a stiff spring beyond a clearance, with smoothed corners.

    `force(y) = -stiffness * d(y)`, where `d` is the smoothed dead band
    `d(y) = r(y - clearance) - r(-y - clearance)` and `r(x) = (x + sqrt(x^2 + s^2)) / 2` is a
    C-infinity ramp of width `s = smoothing`. As `smoothing -> 0` this tends to the piecewise
    linear dead-band spring of the classical hunting models (e.g. the wheelset flange force of
    True & Kaas-Petersen), which is only C0. The force acts on the wheelset, restoring
    (opposite to the lateral displacement `y` of the wheelset relative to the track).

    This is the simple substitute for flange contact. With real profiles the flange force
    already comes out of `contact_geometry`: the contact angle jumps towards the flange
    angle (about 70 deg for S1002), so the lateral component of the normal force rises steeply.

    **Arguments:**

    - `stiffness`: spring rate beyond the clearance (N/m), >= 0.
    - `clearance`: flange clearance (m), >= 0.
    - `smoothing`: corner width (m), > 0.
    """

    stiffness: float | jnp.ndarray = eqx.field(converter=lambda x: jnp.asarray(x, dtype=float))
    clearance: float | jnp.ndarray = eqx.field(converter=lambda x: jnp.asarray(x, dtype=float))
    smoothing: float | jnp.ndarray = eqx.field(converter=lambda x: jnp.asarray(x, dtype=float))

    def __check_init__(self):
        for name in ("stiffness", "clearance", "smoothing"):
            value = getattr(self, name)
            if is_tracer(value):
                continue  # traced under jit / vmap: nothing to check
            v = np.asarray(value)
            if name == "smoothing" and not np.all(v > 0):
                raise ValueError(f"FlangeContact: smoothing must be > 0, got {v}")
            if not np.all(v >= 0):
                raise ValueError(f"FlangeContact: {name} must be >= 0, got {v}")

    def __call__(self, y):
        """Lateral force (N) on the wheelset at lateral displacement `y` (m)."""
        y = jnp.asarray(y, dtype=float)
        return -self.stiffness * soft_deadband(y, self.clearance, self.smoothing)
