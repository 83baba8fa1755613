"""Wheel-rail force strategies: the lateral force and yaw moment the rails exert on a
wheelset, given its motion relative to the track.

`ClosedFormWheelRail` is the conical-profile law of models 1 and 2 (Vermeulen-Johnson
saturation, smoothed flange dead band). `TabulatedWheelRail` (in `_tabulated.py`) uses the
contact package's S1002/UIC60 tables and creep laws.
"""

import abc
from typing import NamedTuple

import equinox as eqx
import jax.numpy as jnp

from .._custom_types import Array, Float
from .._misc import as_param
from ..mechanics import BumpStop
from ._creep import AbstractSaturation, VermeulenJohnsonSaturation, closed_form_creep


class AbstractWheelRail(eqx.Module):
    """Wheel-rail forces on one or several wheelsets (all arguments broadcast)."""

    @abc.abstractmethod
    def forces(self, y_rel, psi, v_rel, v_psi, speed, load_left, load_right):
        """`(F_y, M_z)` on each wheelset, N and N m, in the track frame.

        **Arguments:**

        - `y_rel`, `v_rel`: lateral displacement (m) and velocity (m/s) relative to the
            rails.
        - `psi`, `v_psi`: yaw angle (rad) and yaw rate (rad/s).
        - `speed`: forward speed, m/s (> 0).
        - `load_left`, `load_right`: vertical wheel loads, N (laws with a fixed `mu N`
            ignore them).
        """


class ConicalState(NamedTuple):
    """Contact state of a conical wheelset: lateral shift, roll (rad) and rise (m)."""

    y: jnp.ndarray
    roll: jnp.ndarray
    z: jnp.ndarray


class ClosedFormWheelRail(AbstractWheelRail):
    """Conical wheels, closed-form creep (True & Kaas-Petersen 1984), flange dead band.

    Per wheel `xi = a psi'/V + lambda y/r0`, `eta = y'/V - psi`; on the wheelset
    `F_y = -2 F_eta - F_fl(y)` and `M_z = -2 a F_xi`.

    **Arguments:**

    - `half_gauge`: half distance between contact points `a`, m.
    - `r0`: nominal rolling radius, m.
    - `conicity`: `lambda`, rad.
    - `f11`, `f22`: Kalker coefficients per wheel, N.
    - `mu_n`: friction coefficient times normal load per wheel, N.
    - `flange`: smoothed flange dead band ([`railjax.mechanics.BumpStop`][]).
    - `saturation`: creep saturation strategy.
    """

    half_gauge: Float[Array, ""] = eqx.field(converter=as_param)  # m
    r0: Float[Array, ""] = eqx.field(converter=as_param)  # m
    conicity: Float[Array, ""] = eqx.field(converter=as_param)  # rad
    f11: Float[Array, ""] = eqx.field(converter=as_param)  # N
    f22: Float[Array, ""] = eqx.field(converter=as_param)  # N
    mu_n: Float[Array, ""] = eqx.field(converter=as_param)  # N
    flange: BumpStop
    saturation: AbstractSaturation = VermeulenJohnsonSaturation()

    _positive = ("half_gauge", "r0", "mu_n")
    _nonnegative = ("conicity", "f11", "f22")

    def forces(self, y_rel, psi, v_rel, v_psi, speed, load_left=None, load_right=None):
        del load_left, load_right
        xi = self.half_gauge * v_psi / speed + self.conicity * y_rel / self.r0
        eta = v_rel / speed - psi
        f_xi, f_eta = closed_form_creep(xi, eta, self.f11, self.f22, self.mu_n, self.saturation)
        return -2 * f_eta - self.flange.force(y_rel), -2 * self.half_gauge * f_xi

    def kinematics(self, y_rel, v_rel):
        """Conical wheels roll the wheelset by `lambda y / a` and do not lift it."""
        k = self.conicity / self.half_gauge
        zero = jnp.zeros_like(y_rel)
        return ConicalState(y_rel, k * y_rel, zero), k * v_rel, zero

    def forces_from_state(self, state, psi, v_rel, v_psi, speed, load_left, load_right,
                          phi_track=0.0):
        del phi_track
        return self.forces(state.y, psi, v_rel, v_psi, speed, load_left, load_right)
