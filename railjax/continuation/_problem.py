"""Continuation problems: a residual `G(u, p) = 0` with one scalar parameter `p`.

The predictor-corrector core only needs `residual`. Equilibria, limit cycles (shooting) and
extended systems all plug in by subclassing `AbstractContinuationProblem`.
"""

import abc

import equinox as eqx
import jax
import jax.numpy as jnp

from .._custom_types import Array, Lens, Params, VectorField
from .._misc import as_param
from ._newton import value_and_jacfwd


class StableLens:
    """A lens whose equality is that of its code, so an inline `lambda` does not recompile.

    `eqx.filter_jit` caches on static fields by equality. Two evaluations of the same
    `lambda p: p["mu"]` are different objects, so a fresh lambda per call would retrace the
    whole continuation (about a second). Lenses are compared by code object, defaults and
    closure contents instead: equal source at the same place in the program means equal lens.
    """

    __slots__ = ("fn",)

    def __init__(self, fn):
        self.fn = fn.fn if isinstance(fn, StableLens) else fn

    def __call__(self, params):
        return self.fn(params)

    def _key(self):
        fn = self.fn
        code = getattr(fn, "__code__", None)
        if code is None:
            return (id(fn),)
        cells = tuple(id(c.cell_contents) for c in (fn.__closure__ or ()))
        return (code, id(getattr(fn, "__globals__", None)), fn.__defaults__, cells)

    def __eq__(self, other):
        return isinstance(other, StableLens) and self._key() == other._key()

    def __hash__(self):
        return hash(self._key()[0])


def get_param(params: Params, where: Lens) -> Array:
    """Read the continuation parameter selected by the lens `where`."""
    return where(params)


def set_param(params: Params, where: Lens, value) -> Params:
    """Return `params` with the leaf selected by `where` replaced by `value` (as a float array)."""
    return eqx.tree_at(where, params, jnp.asarray(value, dtype=float))


def check_lens(params: Params, where: Lens) -> Array:
    """Validate that `where(params)` selects a real scalar leaf of `params`; return its value."""
    try:
        leaf = where(params)
    except Exception as e:  # noqa: BLE001 - re-raised with context
        raise ValueError(f"`where` could not be applied to `params`: {e!r}") from e
    leaves = jax.tree_util.tree_leaves(params)
    if not any(leaf is x for x in leaves):
        raise ValueError(
            "`where` must select a leaf of `params` (an array inside the PyTree), e.g. "
            "`where=lambda p: p['mu']`; it returned something that is not one of its leaves."
        )
    arr = jnp.asarray(leaf)
    if arr.shape != ():
        raise ValueError(f"`where` must select a scalar leaf; it selected shape {arr.shape}.")
    if not jnp.issubdtype(arr.dtype, jnp.floating):
        raise ValueError(
            f"`where` must select a floating-point scalar; it selected dtype {arr.dtype}. "
            "Store continuation parameters as float64 arrays."
        )
    return as_param(arr)


class AbstractContinuationProblem(eqx.Module):
    """A system `G(u, p) = 0`, `G: R^m x R -> R^m`, to be followed in `(u, p)`.

    Subclasses implement `residual`. `observe` returns per-point data stored on the branch
    (eigenvalues, Floquet multipliers, amplitudes); it receives the Jacobian `G_u` computed
    for the tangent so that spectra cost no extra differentiation.
    """

    @abc.abstractmethod
    def residual(self, u: Array, p: Array) -> Array:
        """`G(u, p)`, same shape as `u`."""

    def residual_and_jacobian(self, u: Array, p: Array) -> tuple[Array, Array]:
        """`(G(u, p), [G_u | G_p])`, the Jacobian `(m, m + 1)`, for the corrector's Newton
        iterations. Default: both from one forward-mode pass of `residual`. A problem may
        evaluate its Jacobian more cheaply than to the residual's accuracy (Newton's method
        converges to the root of `G` with any good enough approximation of `G'`)."""
        m = u.shape[0]
        return value_and_jacfwd(lambda z: self.residual(z[:m], z[m]),
                                jnp.concatenate([u, p[None]]))

    def coarse(self, whole=False) -> "AbstractContinuationProblem | None":
        """A cheaper approximation of this problem, or `None` (default), whose
        `residual_and_jacobian` gives its residual with the Jacobian that this problem's
        `residual_and_jacobian` returns: that Jacobian is the coarse residual's exact
        derivative. PALC's chord corrector iterates on it first and on this problem after
        (`Chord.coarse`): a shooting residual integrated on the Jacobians' coarser step grid
        (`CycleProblem.jacobian_stride`) costs a fraction of the fine one, and comes with
        its Jacobian from one variational solve. With `whole`, this problem itself with
        the exact derivative of its residual as the Jacobian, a pytree of the same
        structure as the coarse one (the corrector's fine level, where the coarse
        Jacobian does not make the chord on this residual converge)."""
        del whole
        return None

    def freeze(self, u: Array, p: Array, start=False) -> "AbstractContinuationProblem":
        """The problem a corrector solve near `(u, p)` works on; default: `self`.

        PALC calls it once per step, at the predicted point. A problem whose residual has
        a discrete structure of its own (the step sequence of an adaptive integration)
        returns itself with that structure fixed, so that its residual is smooth over the
        corrector's iterations (`CycleProblem(frozen_grid=True)`). `start` (a traced
        bool) marks a correction from a guess rather than from a predictor one step off
        the branch: its iterates may move far from `(u, p)`."""
        del u, p, start
        return self

    def admissible(self, u: Array, p: Array, u_prev: Array, p_prev: Array) -> Array:
        """Whether a corrected point `(u, p)` may follow the accepted point `(u_prev,
        p_prev)` on the branch (a boolean array); default: always. A problem whose residual
        has solutions that are not on the branch (a shooting residual vanishes at an
        equilibrium on the section for any period) rejects a step that lands on one: the
        step is then shrunk, as after a failed correction."""
        del u, p, u_prev, p_prev
        return jnp.asarray(True)

    def observe(self, u: Array, p: Array, jac_u: Array):
        """Per-point data (a PyTree of arrays) stored along the branch. Default: nothing."""
        del u, p, jac_u
        return {}


class EquilibriumProblem(AbstractContinuationProblem):
    """Equilibria of an autonomous vector field `f(t, y, params)` in the parameter `where(params)`.

    **Arguments:**

    - `vector_field`: `f(t, y, params) -> dy/dt` in diffrax's form; `t` is ignored.
    - `params`: any PyTree of float64 arrays.
    - `where`: a lens selecting the scalar continuation parameter, as in `eqx.tree_at`.
    """

    vector_field: VectorField = eqx.field(static=True)
    params: Params
    where: Lens = eqx.field(static=True, converter=StableLens)

    def params_at(self, p):
        return set_param(self.params, self.where, p)

    def residual(self, u, p):
        return self.vector_field(jnp.zeros((), dtype=u.dtype), u, self.params_at(p))

    def observe(self, u, p, jac_u):
        ev = jnp.linalg.eigvals(jac_u)
        # Sort by decreasing real part so column 0 is the leading eigenvalue.
        ev = ev[jnp.argsort(-ev.real)]
        return {"eigenvalues": ev}
