"""Rigid bodies with small-angle coordinates, and the kinematics of points attached to them.

Every body carries the five small-angle coordinates `q = (y, z, phi, chi, psi)`: lateral and
vertical displacement of its centre of gravity and roll, pitch and yaw angles about the
track-frame axes (x forward, y to the left, z up). Longitudinal translation is not a
coordinate (the speed is prescribed), but longitudinal *deflections* of force elements
caused by yaw and pitch are kept.
"""

import equinox as eqx
import jax.numpy as jnp

from .._custom_types import Array, Float
from .._misc import as_param

#: Index of each small-angle coordinate inside a body's pose vector.
POSE = ("y", "z", "phi", "chi", "psi")


class RigidBody(eqx.Module):
    """Mass and principal moments of inertia of a rigid body (small-angle motion).

    **Arguments:**

    - `mass`: kg.
    - `inertia_x`, `inertia_y`, `inertia_z`: roll, pitch and yaw moments of inertia about the
        centre of gravity, kg m^2.
    """

    mass: Float[Array, ""] = eqx.field(converter=as_param)  # kg
    inertia_x: Float[Array, ""] = eqx.field(converter=as_param)  # kg m^2, roll
    inertia_y: Float[Array, ""] = eqx.field(converter=as_param)  # kg m^2, pitch
    inertia_z: Float[Array, ""] = eqx.field(converter=as_param)  # kg m^2, yaw

    _positive = ("mass", "inertia_x", "inertia_y", "inertia_z")

    def mass_diagonal(self) -> Float[Array, "5"]:
        """Diagonal of the mass matrix for the pose `(y, z, phi, chi, psi)`."""
        return jnp.stack([self.mass, self.mass, self.inertia_x, self.inertia_y, self.inertia_z])


def point_jacobian(offset: Float[Array, "*batch 3"]) -> Float[Array, "*batch 3 5"]:
    """Map from a body's pose `(y, z, phi, chi, psi)` to the displacement of an attached point.

    For a point at `offset = (dx, dy, dz)` from the centre of gravity, the small-angle
    displacement is `u = (y, z)` shifted by `theta x offset` with `theta = (phi, chi, psi)`:

    - `u_x = chi dz - psi dy`
    - `u_y = y + psi dx - phi dz`
    - `u_z = z + phi dy - chi dx`

    The generalised force of a point force `F` is `G^T F` with `G = point_jacobian(offset)`,
    which is the transpose rule of virtual work, so springs built on it are conservative.

    **Arguments:**

    - `offset`: `(..., 3)` point positions relative to the centre of gravity, m.

    **Returns:**

    A `(..., 3, 5)` array `G` with `u = G @ q`.
    """
    dx, dy, dz = offset[..., 0], offset[..., 1], offset[..., 2]
    zero = jnp.zeros_like(dx)
    one = jnp.ones_like(dx)
    row_x = jnp.stack([zero, zero, zero, dz, -dy], axis=-1)
    row_y = jnp.stack([one, zero, -dz, zero, dx], axis=-1)
    row_z = jnp.stack([zero, one, dy, -dx, zero], axis=-1)
    return jnp.stack([row_x, row_y, row_z], axis=-2)


def point_displacement(pose: Float[Array, "*batch 5"], offset: Float[Array, "*batch 3"]):
    """Small-angle displacement `(u_x, u_y, u_z)` of a point attached to a body; see
    [`point_jacobian`][]."""
    return jnp.einsum("...ij,...j->...i", point_jacobian(offset), pose)
