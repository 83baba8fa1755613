"""Monodromy matrices from the variational equations with a column-compressed Jacobian.

`jax.jacfwd` through `diffeqsolve` carries one tangent per column of the monodromy through
every stage of every step: `n + 2` linearisations of the vector field per stage for the
shooting Jacobian. Vehicle models are sparse (a wheelset's forces depend on its own
coordinates and its bogie frame's; 384 of the coach's 66 x 66 entries are nonzero), so the
field's Jacobian `J = df/dy` can be had from far fewer linearisations: with the columns
coloured so that no two columns of one colour share a row (Curtis, Powell and Reid, 1974),
`J S` for the 0/1 seed matrix `S` of the colours gives every entry of `J` (19 colours for
the coach, 23 for the 114-state coach-3d, 32 for the 228-state train-2). The sensitivity
`Phi = dy(t)/d(y0, p)` then follows the variational equations of Schupp (DLR), eq. (5),

    y' = f(y, p),    Phi' = J(y, p) Phi + [0 | df/dp],

integrated by the same explicit Runge-Kutta method on the same steps as `y` (the step-size
controller looks at `y` only). For an explicit Runge-Kutta method this is exactly the
derivative of the discrete flow map at frozen step sizes (the method commutes with
linearisation), so its error is that of the primal flow, O(TOL), as for `jacfwd`.

On a given step grid (a corrector's frozen one) `scheme="rk4"` integrates `Phi` instead
by the classical fourth-order Runge-Kutta method on the same steps, with `J` at the step
ends and midpoints only: two linearisations a step instead of six (Tsit5), at an
`O(h^4)` error rather than the discrete map's exact derivative (`variational_flow`);
`scheme="rk4x2"` takes two RK4 steps in each.
"""

import warnings

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .._custom_types import Array, Lens, Params, VectorField
from ._flow import Flow, GridSteps


class JacobianSparsity:
    """The sparsity pattern of a vector field's Jacobian `df/dy`, with a column colouring.

    Hashable and compared by content, so it can be a static field of a jitted problem.

    **Arguments:**

    - `pattern`: boolean `(n, n)` array, `pattern[i, j]` where `df_i/dy_j` may be nonzero.
      It must hold every entry that is nonzero at *any* state the integration visits: an
      entry missing from it is silently folded into another column's (see
      `detect_sparsity`, which checks a detected pattern on states it was not built from).

    **Attributes:** `n`, `colors` (the colour of each column, a greedy (DSATUR or largest-first)
    colouring of the column intersection graph), `num_colors`.

    !!! example

        ```python
        sp = rj.periodic.JacobianSparsity(np.abs(jac) > 0)
        sp.num_colors        # linearisations per stage instead of n
        ```
    """

    def __init__(self, pattern):
        pattern = np.asarray(pattern, dtype=bool)
        if pattern.ndim != 2 or pattern.shape[0] != pattern.shape[1] or pattern.shape[0] == 0:
            raise ValueError(f"JacobianSparsity needs a square (n, n) pattern, got shape "
                             f"{pattern.shape}")
        self.pattern = pattern
        self.pattern.setflags(write=False)
        self.colors = _greedy_colors(pattern)
        self.colors.setflags(write=False)
        self._groups = None  # the rows grouped for `matmul`, built on its first call
        self._hash = hash((pattern.shape, pattern.tobytes()))

    @property
    def n(self) -> int:
        return self.pattern.shape[0]

    @property
    def num_colors(self) -> int:
        return int(self.colors.max()) + 1

    def __hash__(self):
        return self._hash

    def __eq__(self, other):
        return (isinstance(other, JacobianSparsity) and other.pattern.shape == self.pattern.shape
                and bool(np.array_equal(other.pattern, self.pattern)))

    def __repr__(self):
        return (f"JacobianSparsity(n={self.n}, nonzeros={int(self.pattern.sum())}, "
                f"colors={self.num_colors})")

    def seeds(self) -> np.ndarray:
        """The `(num_colors, n)` seed matrix: row `c` sums the unit vectors of colour `c`."""
        s = np.zeros((self.num_colors, self.n))
        s[self.colors, np.arange(self.n)] = 1.0
        return s

    @property
    def max_row_nonzeros(self) -> int:
        return int(self.pattern.sum(axis=1).max())

    def _slots(self):
        """The rows grouped by their nonzero count, each group padded to its widest row:
        a list of `(rows, cols, colors, mask)` (`(g,)`, `(g, w)`, `(g, w)`, `(g, w)`) and
        the permutation that puts the groups' rows back in order. A group holds the rows
        with `c` to `1.5 c` nonzeros, so padding adds at most half a row's entries (coach-3d:
        961 slots for 815 entries, where one width for all rows, 22, took 2508). Built
        once (the pattern is immutable)."""
        if self._groups is not None:
            return self._groups
        counts = self.pattern.sum(axis=1).astype(np.int64)
        order = np.argsort(counts, kind="stable")
        groups, start = [], 0
        while start < self.n:
            stop = start
            limit = max(1.5 * counts[order[start]], counts[order[start]] + 1)
            while stop < self.n and counts[order[stop]] <= limit:
                stop += 1
            rows = np.sort(order[start:stop])
            width = int(counts[rows].max())
            cols = np.zeros((rows.size, max(width, 1)), dtype=np.int32)
            mask = np.zeros((rows.size, max(width, 1)))
            for a, i in enumerate(rows):
                js = np.nonzero(self.pattern[i])[0]
                cols[a, : js.size] = js
                mask[a, : js.size] = 1.0
            groups.append((rows, cols, self.colors[cols].astype(np.int32), mask))
            start = stop
        back = np.empty(self.n, dtype=np.int64)
        back[np.concatenate([g[0] for g in groups])] = np.arange(self.n)
        self._groups = (groups, back)
        return self._groups

    def matmul(self, compressed: Array, phi: Array) -> Array:
        """`J @ phi` from `compressed = J @ seeds().T` `(n, num_colors)`, without forming `J`.

        Row `i` of `J` has its entries at the columns of row `i` of the pattern, each read
        from `compressed` at its column's colour; the product gathers the rows of `phi` at
        those columns, about `nonzeros x phi.shape[1]` multiply-adds instead of
        `n^2 phi.shape[1]` (114-state coach-3d: 815 of 12996 entries). The rows are taken
        in groups of similar counts (`_slots`). Patterns with a row denser than half the
        columns take the dense product.
        """
        if self.max_row_nonzeros == 0:
            return jnp.zeros_like(phi)
        if 2 * self.max_row_nonzeros > self.n:
            return self.decompress(compressed) @ phi
        groups, back = self._slots()
        parts = []
        for rows, cols, colors, mask in groups:
            values = compressed[rows[:, None], colors] * jnp.asarray(mask, compressed.dtype)
            out = values[:, 0, None] * phi[cols[:, 0]]
            for k in range(1, cols.shape[1]):
                out = out + values[:, k, None] * phi[cols[:, k]]
            parts.append(out)
        return jnp.concatenate(parts)[back]

    def decompress(self, compressed: Array) -> Array:
        """The dense `(n, n)` Jacobian from `compressed = J @ seeds().T` `(n, num_colors)`."""
        # `compressed @ seeds()` puts `compressed[i, colors[j]]` at `(i, j)`; a matrix product
        # here is several times faster than the equivalent gather on XLA's CPU backend.
        seeds = jnp.asarray(self.seeds(), dtype=compressed.dtype)
        return (compressed @ seeds) * jnp.asarray(self.pattern, dtype=compressed.dtype)


def _greedy_colors(pattern: np.ndarray) -> np.ndarray:
    """Colour the columns so that two columns sharing a nonzero row differ: the fewer colours
    of a largest-first greedy colouring and of DSATUR (Brelaz, 1979: next the column whose
    coloured neighbours use the most colours, ties to the most neighbours). Each colour is
    one linearisation per stage: DSATUR needs 23 for coach-3d where largest-first needs 27,
    19 for the coach against 22 (at least the largest row count, 22 and 17)."""
    n = pattern.shape[1]
    p = pattern.astype(np.int64)
    conflict = (p.T @ p) > 0
    np.fill_diagonal(conflict, False)
    degree = conflict.sum(axis=1)
    largest_first = -np.ones(n, dtype=np.int64)
    for j in np.argsort(-pattern.sum(axis=0), kind="stable"):
        taken = np.zeros(n + 1, dtype=bool)
        taken[largest_first[conflict[j] & (largest_first >= 0)]] = True
        largest_first[j] = int(np.argmin(taken))
    dsatur = -np.ones(n, dtype=np.int64)
    near = np.zeros((n, n + 1), dtype=bool)  # near[j, c]: a neighbour of j has colour c
    saturation = np.zeros(n, dtype=np.int64)
    for _ in range(n):
        free = np.nonzero(dsatur < 0)[0]
        j = free[np.lexsort((-degree[free], -saturation[free]))[0]]
        c = int(np.argmin(near[j]))
        dsatur[j] = c
        fresh = conflict[j] & ~near[:, c]
        near[fresh, c] = True
        saturation[fresh] += 1
    return dsatur if dsatur.max(initial=-1) < largest_first.max(initial=-1) else largest_first


def detect_sparsity(
    f: VectorField,
    params: Params,
    states,
    *,
    check_states=None,
    rtol: float = 1e-9,
) -> JacobianSparsity | None:
    """The sparsity of `df/dy` from dense Jacobians at sample states, checked on others.

    The pattern is the union of the nonzero entries of `jax.jacfwd(f)` over `states` (rows
    of an `(k, n)` array; non-finite Jacobians are skipped). It is then checked on
    `check_states` (default: `states` perturbed by 1 % of their spread, a fresh sample):
    the Jacobian recovered from the coloured linearisations must equal the dense one to
    `rtol` of its largest entry, or `None` is returned (a pattern that misses an entry, or
    a field whose structure changes from state to state more than the samples show).

    A numerically detected pattern can only cover what the samples exercise: an element
    that engages only at large amplitude (a bump stop) and couples coordinates that nothing
    else couples would be missed. Sample the states the integration will visit, or pass a
    `JacobianSparsity` built from the model's structure.

    **Returns:** a `JacobianSparsity`, or `None` (no finite sample, or the check failed).
    """
    states = np.atleast_2d(np.asarray(states, dtype=float))
    if check_states is None:
        rng = np.random.default_rng(1)
        spread = np.std(states, axis=0) + 1e-3 * (1 + np.abs(states).max(axis=0))
        check_states = states + 0.01 * spread * rng.standard_normal(states.shape)
    check_states = np.atleast_2d(np.asarray(check_states, dtype=float))
    # One compiled batch for both sets of states.
    jac = jax.jit(jax.vmap(jax.jacfwd(lambda y, a: f(0.0, y, a)), in_axes=(0, None)))
    dense = np.asarray(jac(jnp.asarray(np.concatenate([states, check_states])), params))
    finite = np.all(np.isfinite(dense), axis=(1, 2))
    found, check = dense[: len(states)][finite[: len(states)]], dense[len(states):][
        finite[len(states):]]
    if len(found) == 0 or len(check) == 0:
        return None
    sparsity = JacobianSparsity(np.any(found != 0, axis=0))
    # The coloured linearisations at a state give `J @ seeds.T` (linear in the seed), so
    # the check needs no second program: recover `J` from that product and compare.
    seeds = sparsity.seeds()
    recovered = (check @ seeds.T @ seeds) * sparsity.pattern  # `decompress`, batched
    scale = np.max(np.abs(check))
    err = np.max(np.abs(recovered - check))
    if not err <= rtol * max(scale, 1e-300):
        return None
    return sparsity


def _y_norm(error):
    return optx.rms_norm(error[0])


VARIATIONAL_SCHEMES = ("stages", "rk4", "rk4x2")


def variational_flow(
    flow: Flow,
    f: VectorField,
    y0: Array,
    params: Params,
    where: Lens,
    t1,
    sparsity: JacobianSparsity,
    grid: Array | None = None,
    scheme: str = "stages",
):
    """`(y(t1), dy(t1)/dy0, dy(t1)/dp)` by the variational equations with coloured Jacobians.

    `p = where(params)` is the scalar parameter of the last column. `flow.solver` must be
    an explicit Runge-Kutta method (the variational system is integrated with it on the
    primal's steps; an implicit method would need the whole system in its stage solves).
    With `grid` (fractions of `t1`, as `Flow.step_grid` returns them) the steps are
    `t1 * grid` instead of `flow`'s adaptive ones. Returns all-NaN arrays if the
    integration failed, as `Flow.flow` does.

    `scheme` says how the sensitivity is integrated:

    - "stages" (default): by `flow`'s own method at every stage of every step, `y` and
      `Phi` together: the exact derivative of the discrete flow map (the method commutes
      with linearisation), `num_colors + 1` linearisations of the field per stage.
    - "rk4" (needs `grid`): `y` by `flow`'s method on the grid, `Phi` by the classical
      fourth-order Runge-Kutta method on the same steps, with the field's Jacobian at the
      step ends and at the midpoint (`y` there from the method's dense output): two
      linearisations a step instead of six (Tsit5), four products `J Phi` instead of six,
      four stages of arithmetic on the `(n, n + 1)` sensitivity instead of seven. Its
      error is `O(h^4)`, not the discrete map's derivative: on coach-3d's hunting orbit
      on the corrector's strided grid 2.3-2.6x faster, with the leading multipliers as
      accurate as "stages" clear of the flanges (5e-6 relative at 70 m/s) and 3x more so
      in flange contact (3e-4 against 1e-3 at 150 m/s), where "stages" differentiates the
      contact's kinks (benchmarks/README.md, "v25").
    - "rk4x2" (needs `grid`): the same with each step cut into two RK4 steps (`J` also at
      the quarter points): four linearisations and eight products a step, 16x less
      truncation error. On coach-3d's strided grid 1.5-1.8x faster than "stages" and its
      monodromy 2.5x more accurate clear of the flanges (4.7e-6 against 1.2e-5 at 70
      m/s), 2x in flange contact (benchmarks/README.md, "v26").
    """
    n = y0.shape[0]
    if sparsity.n != n:
        raise ValueError(f"the sparsity pattern is {sparsity.n} x {sparsity.n} but the state "
                         f"has {n} components")
    if scheme not in VARIATIONAL_SCHEMES:
        raise ValueError(f"scheme must be one of {VARIATIONAL_SCHEMES}, got {scheme!r}")
    if scheme in ("rk4", "rk4x2"):
        if grid is None:
            raise ValueError(f'scheme="{scheme}" integrates on a given step grid: pass grid')
        return _variational_rk4(flow, f, y0, params, where, t1, sparsity, grid,
                                substeps=2 if scheme == "rk4x2" else 1)
    p0 = where(params)
    lins = _coloured_linearisations(f, where, sparsity, y0.dtype)

    def rhs(t, state, args):
        y, phi = state
        par, p = args
        fy, jac, dfdp = lins(t, y, par, p)
        return fy, sparsity.matmul(jac, phi).at[:, n].add(dfdp)

    if grid is None:
        controller = flow.controller()
        if not isinstance(controller, dfx.PIDController):
            raise ValueError("variational_flow needs a PIDController step-size controller, "
                             f"got {type(controller).__name__}")
        # `flow`'s solver, tolerances, adjoint and budget; the error measured on `y` alone.
        controller = eqx.tree_at(lambda c: c.norm, controller, _y_norm)
        dt0 = flow.dt0
    else:
        t1 = jnp.asarray(t1, dtype=y0.dtype)
        controller, dt0 = GridSteps(t1 * grid), None
    phi0 = jnp.eye(n, n + 1, dtype=y0.dtype)
    sol = dfx.diffeqsolve(
        dfx.ODETerm(rhs), flow.solver, 0.0, t1, dt0, (y0, phi0),
        args=(params, p0), saveat=dfx.SaveAt(t1=True), stepsize_controller=controller,
        adjoint=flow.adjoint,
        max_steps=flow.max_steps, throw=False,
    )
    ok = sol.result == dfx.RESULTS.successful
    if grid is not None:
        ok = ok & jnp.all(jnp.isfinite(grid))
    y1 = jnp.where(ok, sol.ys[0][-1], jnp.nan)
    phi = jnp.where(ok, sol.ys[1][-1], jnp.nan)
    return y1, phi[:, :n], phi[:, n]


def _coloured_linearisations(f, where, sparsity, dtype):
    """`(t, y, params, p) -> (f, J @ seeds().T, df/dp)` at `y` and the parameter `p` (set
    into `params` by `where`): the field, its compressed Jacobian `(n, k)` and its
    derivative in the parameter `(n,)`, from `k + 1` linearisations in one `vmap`."""
    n = sparsity.n
    seeds = jnp.asarray(sparsity.seeds(), dtype=dtype)
    k = seeds.shape[0]
    dys = jnp.concatenate([seeds, jnp.zeros((1, n), dtype)])
    dps = jnp.concatenate([jnp.zeros((k,), dtype), jnp.ones((1,), dtype)])

    def lins(t, y, params, p):
        def g(z, q):
            return f(t, z, eqx.tree_at(where, params, q))

        fy, lin = jax.vmap(lambda dy, dp: jax.jvp(g, (y, p), (dy, dp)), out_axes=(None, 0))(
            dys, dps)
        return fy, lin[:k].T, lin[k]

    return lins


def _variational_rk4(flow, f, y0, params, where, t1, sparsity, grid, substeps=1):
    """`variational_flow(scheme="rk4")`: `y` by `flow.solver` on `t1 * grid`, `Phi` by the
    classical RK4 on the same steps, each cut into `substeps` equal ones ("rk4x2": 2), with
    `J` at their ends and midpoints (`y` there from the step's dense output). `J` at a
    step's end is the next step's start: `2 substeps` linearisations a step."""
    n = y0.shape[0]
    dtype = y0.dtype
    solver = flow.solver
    term = dfx.ODETerm(f)
    t1 = jnp.asarray(t1, dtype=dtype)
    times = t1 * grid
    steps = jnp.sum(grid < 1.0)  # `times[steps]` is `t1`; the entries after it repeat it
    p0 = where(params)
    field_lins = _coloured_linearisations(f, where, sparsity, dtype)

    def lins(t, y):
        _, jac, dfdp = field_lins(t, y, params, p0)
        return jac, dfdp

    def rate(jac, dfdp, phi):
        return sparsity.matmul(jac, phi).at[:, n].add(dfdp)

    def step(i, carry):
        y, phi, jac, dfdp, state = carry
        ta, tb = times[i], times[i + 1]
        y1, _, dense, state, _ = solver.step(term, ta, tb, y, params, state, False)
        interp = solver.interpolation_cls(t0=ta, t1=tb, **dense)
        h = (tb - ta) / substeps
        for j in range(substeps):
            t_mid, t_end = ta + (j + 0.5) * h, ta + (j + 1) * h
            jac_mid, dfdp_mid = lins(t_mid, interp.evaluate(t_mid))
            jac1, dfdp1 = lins(t_end, y1 if j == substeps - 1 else interp.evaluate(t_end))
            k1 = rate(jac, dfdp, phi)
            k2 = rate(jac_mid, dfdp_mid, phi + (0.5 * h) * k1)
            k3 = rate(jac_mid, dfdp_mid, phi + (0.5 * h) * k2)
            k4 = rate(jac1, dfdp1, phi + h * k3)
            phi = phi + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            jac, dfdp = jac1, dfdp1
        return y1, phi, jac, dfdp, state

    jac0, dfdp0 = lins(times[0], y0)
    state0 = solver.init(term, times[0], times[1], y0, params)
    phi0 = jnp.eye(n, n + 1, dtype=dtype)
    y1, phi, *_ = jax.lax.fori_loop(0, steps, step, (y0, phi0, jac0, dfdp0, state0))
    ok = jnp.all(jnp.isfinite(grid)) & jnp.all(jnp.isfinite(y1)) & jnp.all(jnp.isfinite(phi))
    y1 = jnp.where(ok, y1, jnp.nan)
    phi = jnp.where(ok, phi, jnp.nan)
    return y1, phi[:, :n], phi[:, n]


def is_explicit_rk(solver) -> bool:
    """Whether `solver` is an explicit Runge-Kutta method (`variational_flow` can use it)."""
    return isinstance(solver, dfx.AbstractERK)


def sparsity_for(jacobian_sparsity, flow: Flow, f: VectorField, params: Params, states,
                 n: int) -> JacobianSparsity | None:
    """The `JacobianSparsity` for `continue_cycles(jacobian_sparsity=...)`.

    "auto": detected (`detect_sparsity`) for more than 20 states when `flow` is an explicit
    Runge-Kutta method with a `PIDController`, and kept if its colours plus one cost less
    than half the `n + 2` tangents of the dense Jacobian; else `None` (dense `jacfwd`).
    """
    if jacobian_sparsity is None:
        return None
    if isinstance(jacobian_sparsity, str):
        if jacobian_sparsity != "auto":
            raise ValueError('jacobian_sparsity must be "auto", None or a JacobianSparsity, '
                             f"got {jacobian_sparsity!r}")
        if n <= 20 or not is_explicit_rk(flow.solver) or not isinstance(
                flow.controller(), dfx.PIDController):
            return None
        sp = detect_sparsity(f, params, states)
        if sp is None or sp.num_colors + 1 > 0.5 * (n + 2):
            return None
        return sp
    if not isinstance(jacobian_sparsity, JacobianSparsity):
        raise ValueError('jacobian_sparsity must be "auto", None or a JacobianSparsity, got '
                         f"{type(jacobian_sparsity).__name__}")
    if jacobian_sparsity.n != n:
        raise ValueError(f"jacobian_sparsity is for {jacobian_sparsity.n} states, the cycle "
                         f"has {n}")
    if not is_explicit_rk(flow.solver):
        warnings.warn("jacobian_sparsity needs an explicit Runge-Kutta flow; the dense "
                      "Jacobian is used instead", stacklevel=3)
        return None
    return jacobian_sparsity

