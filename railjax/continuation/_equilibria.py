"""`continue_equilibria`: branches of equilibria with fold, Hopf and branch-point location."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._custom_types import Array, Lens, Params, VectorField
from .._kernels import kernel
from .._misc import check_finite_tree, check_float64
from .._results import _STOPPED_OK, raise_if
from ._branch import BRANCH_POINT, FOLD, HOPF, EquilibriumBranch, SpecialPoints
from ._driver import RawBranch, _start, _step, run_continuation, run_continuation_scan
from ._hopf import first_lyapunov, locate_hopf, normalise_eigenvector
from ._locate import locate_branch_point, locate_fold
from ._palc import PALC
from ._problem import EquilibriumProblem, check_lens

_COMPLEX_TOL = 1e-8


def _unstable_counts(ev):
    scale = 1.0 + jnp.abs(ev)
    pos = ev.real > 1e-12 * scale
    cplx = jnp.abs(ev.imag) > _COMPLEX_TOL * scale
    return jnp.sum(pos, axis=-1), jnp.sum(pos & cplx, axis=-1)


def _crossing_pair(ev):
    """Real part and index of the eigenvalue with `Im > 0` nearest the imaginary axis."""
    cplx = ev.imag > _COMPLEX_TOL * (1.0 + jnp.abs(ev))
    score = jnp.where(cplx, jnp.abs(ev.real), jnp.inf)
    k = jnp.argmin(score)
    return ev[k].real, k


def _hopf_crossings(ev, n_cplx):
    """Which complex pair crosses the imaginary axis in which step: a mask `(k - 1, n)`.

    Each eigenvalue with `Im > 0` at point `i + 1` is matched to the nearest eigenvalue with
    `Im > 0` at point `i`; the pair crosses in step `i` when the signs of the two real parts
    differ (the threshold of `_unstable_counts`). Two pairs crossing in the same step give
    two entries. A step where the count of unstable complex eigenvalues changes but no
    matched pair crosses (a pair that turned complex in the right half-plane, or a matching
    confused by a long step) keeps the old rule: one entry, the pair nearest the axis.
    """
    a, b = ev[:-1], ev[1:]  # (k - 1, n)

    def upper(x):
        return x.imag > _COMPLEX_TOL * (1.0 + jnp.abs(x))

    dist = jnp.abs(b[:, :, None] - a[:, None, :])  # (k - 1, n at i + 1, n at i)
    dist = jnp.where(upper(a)[:, None, :], dist, jnp.inf)
    partner = jnp.argmin(dist, axis=-1)
    a_match = jnp.take_along_axis(a, partner, axis=-1)

    def positive(x):
        return x.real > 1e-12 * (1.0 + jnp.abs(x))

    cross = upper(b) & upper(a_match) & (positive(a_match) != positive(b))
    fallback = (n_cplx[:-1] != n_cplx[1:]) & ~jnp.any(cross, axis=-1)
    _, k_near = jax.vmap(_crossing_pair)(b)
    cross = cross | (fallback[:, None] & (jnp.arange(ev.shape[1])[None, :] == k_near[:, None]))
    return cross, partner


def _duplicates(p, u, omega, usable, p_rtol=1e-8, omega_rtol=1e-6, u_rtol=1e-6):
    """`dup[j]`: slot `j` repeats an earlier usable slot (same `p`, `omega` and `u`).

    Two candidates of one step can converge to the same Hopf point (two entries for one pair,
    or a pair counted once by the matching and once by the fallback), and a branch that comes
    back (an isola, a doubled-back path) meets the same point again. A Hopf point is the same
    when `p` agrees to `p_rtol`, `omega` to `omega_rtol` and the equilibrium `u` to `u_rtol`
    (relative, max-norm); the eigenvector is not compared because at a semisimple double pair
    (two identical uncoupled modes) it is not unique. Different modes that cross at nearby
    or even equal speeds have different `omega` and stay separate.
    """
    s = p.shape[0]

    def close(x, y, rtol):
        return jnp.abs(x - y) <= rtol * jnp.maximum(1.0, jnp.maximum(jnp.abs(x), jnp.abs(y)))

    same = (close(p[:, None], p[None, :], p_rtol)
            & close(omega[:, None], omega[None, :], omega_rtol)
            & jnp.all(close(u[:, None, :], u[None, :, :], u_rtol), axis=-1))
    earlier = jnp.arange(s)[None, :] < jnp.arange(s)[:, None]  # [j, k]: k before j
    return jnp.any(same & earlier & usable[None, :], axis=-1) & usable


def _first_indices(mask, size):
    (idx,) = jnp.nonzero(mask, size=size, fill_value=-1)
    return idx


def _interp(raw: RawBranch, i, t):
    t = jnp.clip(jnp.where(jnp.isfinite(t), t, 0.5), 0.0, 1.0)
    u = raw.u[i] + t * (raw.u[i + 1] - raw.u[i])
    p = raw.p[i] + t * (raw.p[i + 1] - raw.p[i])
    return u, p


def _sign_change(a, b):
    return (jnp.sign(a) * jnp.sign(b)) < 0


def _locate_all(problem: EquilibriumProblem, alg: PALC, raw: RawBranch, max_special: int,
                events: tuple, lyapunov: bool = True) -> SpecialPoints:
    """Detect sign changes of the test functions along `raw` and locate each special point."""
    n = raw.u.shape[1]
    npts = raw.u.shape[0]
    i = jnp.arange(npts - 1)
    pair = (i + 1) < raw.num_points
    tau_p, det = raw.tests[:, 0], raw.tests[:, 1]
    ev = raw.observed["eigenvalues"]
    _, n_cplx = _unstable_counts(ev)
    # Hopf candidates are (step, eigenvalue) pairs, flattened: two pairs crossing in one
    # step are two candidates.
    hopf_cross, partner = _hopf_crossings(ev, n_cplx)
    masks = {
        FOLD: pair & _sign_change(tau_p[:-1], tau_p[1:]),
        HOPF: (pair[:, None] & hopf_cross).reshape(-1),
        BRANCH_POINT: pair & _sign_change(det[:-1], det[1:]),
    }
    names = {FOLD: "fold", HOPF: "hopf", BRANCH_POINT: "branch_point"}
    slots = []
    for kind in (FOLD, HOPF, BRANCH_POINT):
        idx = _first_indices(masks[kind], max_special)
        on = jnp.asarray(names[kind] in events)
        slots.append((kind, idx, (idx >= 0) & on))

    def nan_slot(kind, i0):
        return (
            jnp.full((), jnp.nan), jnp.full((n,), jnp.nan), jnp.full((), jnp.nan),
            jnp.full((n,), jnp.nan + 0j), jnp.full((), jnp.nan), jnp.asarray(False),
            jnp.full((), jnp.nan),
        )

    def do_fold(i0):
        t = tau_p[i0] / (tau_p[i0] - tau_p[i0 + 1])
        u0, p0 = _interp(raw, i0, t)
        a = alg.jacobian(problem, u0, p0)[:, :n]
        v0 = jnp.linalg.svd(a)[2][-1]
        loc = locate_fold(problem, u0, p0, v0)
        v = loc.extra / jnp.linalg.norm(loc.extra)
        nan = jnp.full((), jnp.nan)
        return loc.p, loc.u, nan, v + 0j, nan, loc.converged, loc.precision

    def do_bp(i0):
        t = det[i0] / (det[i0] - det[i0 + 1])
        u0, p0 = _interp(raw, i0, t)
        a = alg.jacobian(problem, u0, p0)[:, :n]
        w0 = jnp.linalg.svd(a)[0][:, -1]
        loc = locate_branch_point(problem, u0, p0, w0)
        nan = jnp.full((), jnp.nan)
        return loc.p, loc.u, nan, loc.extra + 0j, nan, loc.converged, loc.precision

    def do_hopf(flat):
        # The pair that crossed: eigenvalue j at point i0 + 1 and its partner at i0.
        i0, j = flat // n, flat % n
        lam1 = ev[i0 + 1, j]
        lam0 = ev[i0, partner[i0, j]]
        t = lam0.real / (lam0.real - lam1.real)
        u0, p0 = _interp(raw, i0, t)
        lam_t = lam0 + jnp.clip(jnp.where(jnp.isfinite(t), t, 0.5), 0.0, 1.0) * (lam1 - lam0)
        a = alg.jacobian(problem, u0, p0)[:, :n]
        lam, vecs = jnp.linalg.eig(a)
        # At the guess, the eigenvalue of that pair: nearest the interpolated one (Im > 0).
        upper = lam.imag > _COMPLEX_TOL * (1.0 + jnp.abs(lam))
        k = jnp.argmin(jnp.where(upper, jnp.abs(lam - 1j * lam_t.imag), jnp.inf))
        loc = locate_hopf(problem, u0, p0, lam[k].imag, vecs[:, k])
        omega = loc.extra[0]
        q = loc.extra[1:n + 1] + 1j * loc.extra[n + 1:]
        q = q / jnp.linalg.norm(q)
        if lyapunov:
            l1 = first_lyapunov(problem, loc.u, loc.p, omega, q)
        else:
            l1 = jnp.full((), jnp.nan)
        return loc.p, loc.u, omega, q, l1, loc.converged, loc.precision

    locators = {FOLD: do_fold, HOPF: do_hopf, BRANCH_POINT: do_bp}
    out = []
    for kind, idx, valid in slots:
        fn = locators[kind]

        def one(args, fn=fn, kind=kind):
            i0, ok = args
            i_safe = jnp.maximum(i0, 0)
            return jax.lax.cond(ok, fn, lambda j: nan_slot(kind, j), i_safe)

        res = jax.lax.map(one, (idx, valid))
        if kind == HOPF:
            # One entry per distinct Hopf point (see `_duplicates`); the branch index is
            # the step's first point.
            p_h, u_h, om_h, conv_h = res[0], res[1], res[2], res[5]
            valid = valid & ~_duplicates(p_h, u_h, om_h, valid & conv_h)
            idx = jnp.where(idx >= 0, idx // n, idx)
        out.append((kind, idx, valid, res))

    def cat(k):
        return jnp.concatenate([r[3][k] for r in out], axis=0)

    return SpecialPoints(
        kind=jnp.concatenate([jnp.full((max_special,), r[0]) for r in out]),
        index=jnp.concatenate([r[1] for r in out]),
        p=cat(0),
        y=cat(1),
        omega=cat(2),
        eigenvector=cat(3),
        lyapunov=cat(4),
        valid=jnp.concatenate([r[2] for r in out]),
        converged=cat(5),
        precision=cat(6),
    )


@eqx.filter_jit
def _candidates(raw: RawBranch):
    """Whether the branch has any fold, Hopf or branch-point candidate: the masks of
    `_locate_all`, reduced to three flags.

    For models of more than 20 states `continue_equilibria` hands only the kinds that occur
    to the compiled locator, so that a branch without folds does not compile the fold
    system (second derivatives of the model: on the coach the three locators compile in
    36 s, the Hopf system alone in 20 s). Small models keep one locator program for every
    branch, whatever it holds (no recompilation between runs).
    """
    pair = (jnp.arange(raw.u.shape[0] - 1) + 1) < raw.num_points
    tau_p, det = raw.tests[:, 0], raw.tests[:, 1]
    cross, _ = _branch_crossings(raw)
    return (jnp.any(pair & _sign_change(tau_p[:-1], tau_p[1:])), jnp.any(cross),
            jnp.any(pair & _sign_change(det[:-1], det[1:])))


# -- Hopf points by a secant on the crossing pair's real part (large models) ----------------


def hopf_locator_for(hopf_locator, n: int) -> str:
    """"newton" (the Hopf system) or "secant" for `hopf_locator` on an `n`-state model."""
    if hopf_locator == "auto":
        return "secant" if n > 20 else "newton"
    if hopf_locator not in ("newton", "secant"):
        raise ValueError(f'hopf_locator must be "auto", "newton" or "secant", got '
                         f"{hopf_locator!r}")
    return hopf_locator


def _branch_crossings(raw: RawBranch):
    """`_hopf_crossings` of a recorded branch, limited to its steps between computed points."""
    ev = raw.observed["eigenvalues"]
    _, n_cplx = _unstable_counts(ev)
    cross, partner = _hopf_crossings(ev, n_cplx)
    pair = (jnp.arange(raw.u.shape[0] - 1) + 1) < raw.num_points
    return cross & pair[:, None], partner


_crossings = eqx.filter_jit(_branch_crossings)


@eqx.filter_jit
def _spectrum(problem, alg, u, p):
    a = alg.jacobian(problem, u, p)[:, :u.shape[0]]
    return jnp.linalg.eig(a)


_first_lyapunov_jit = eqx.filter_jit(first_lyapunov)


def _upper_nearest(lam, target):
    upper = lam.imag > _COMPLEX_TOL * (1.0 + np.abs(lam))
    return int(np.argmin(np.where(upper, np.abs(lam - target), np.inf)))


def _secant_hopfs(problem, alg, raw: RawBranch, p_span, max_steps: int, max_special: int,
                  lyapunov: bool, max_iter: int = 30, rtol: float = 1e-13):
    """Hopf points located by an Illinois iteration on `Re(lambda)` of the crossing pair.

    Each iterate is a correction of the run's own compiled step (on the hyperplane through a
    point of the chord between the two branch points, orthogonal to the interpolated
    tangent), whose spectrum the step computes anyway; `omega` and the eigenvector come
    from one eigendecomposition at the last iterate. No second derivatives of the model
    are compiled (the Hopf system's Jacobian needs `d(A q)/du`: 20 s of compilation for
    the coach). Converged when the speed moves by less than `rtol (1 + |p|)` (or the real
    part is zero); `precision` is that last move.
    """
    n = raw.u.shape[1]
    k = int(raw.num_points)
    cross, partner = (np.asarray(x) for x in _crossings(raw))
    ev = np.asarray(raw.observed["eigenvalues"])
    u, p, tau = np.asarray(raw.u), np.asarray(raw.p), np.asarray(raw.tau)
    w = np.asarray(alg.weights(n, jnp.float64))
    out = []
    for flat in np.flatnonzero(cross.reshape(-1))[:max_special]:
        i0, j = divmod(int(flat), n)
        if i0 + 1 >= k:
            continue
        lam_a, lam_b = ev[i0, partner[i0, j]], ev[i0 + 1, j]
        xa = np.concatenate([u[i0], p[i0:i0 + 1]])
        xb = np.concatenate([u[i0 + 1], p[i0 + 1:i0 + 2]])
        ta, tb = tau[i0], tau[i0 + 1]
        ga, gb = float(lam_a.real), float(lam_b.real)
        la, lb = lam_a, lam_b
        best, converged, precision, side, x_prev = None, False, np.inf, 0, xb
        for _ in range(max_iter):
            t = ga / (ga - gb) if ga != gb else np.nan
            if not 0.0 <= t <= 1.0:  # no sign change (a candidate by the count fallback)
                t = 0.5
            x = xa + t * (xb - xa)
            tn = ta + t * (tb - ta)
            tn = tn / np.sqrt(np.sum(w * tn * tn))
            state = _start(problem, alg, x[:n], np.float64(x[n]), np.asarray(1.0), tn)
            st = _step(problem, alg, state, p_span, max_steps)
            if not bool(st.accepted):
                break
            lam = np.asarray(st.observed["eigenvalues"])
            lc = lam[_upper_nearest(lam, la + t * (lb - la))]
            gc = float(lc.real)
            xc = np.concatenate([np.asarray(st.u), np.asarray(st.p).reshape(1)])
            if not (np.isfinite(gc) and np.all(np.isfinite(xc))):
                break
            best = (xc, lc)
            precision = abs(float(xc[n]) - float(x_prev[n]))
            if gc == 0.0 or precision <= rtol * (1.0 + abs(float(xc[n]))):
                converged = True
                break
            if gc * gb < 0:
                xa, ta, ga, la = xb, tb, gb, lb
                side = 0
            else:
                ga = ga / 2 if side == 1 else ga  # Illinois
                side = 1
            xb, tb, gb, lb = xc, np.asarray(st.tau), gc, lc
            x_prev = xc
        if best is None:
            continue
        xc, lc = best
        lam, vecs = (np.asarray(a) for a in _spectrum(problem, alg, jnp.asarray(xc[:n]),
                                                      jnp.asarray(np.float64(xc[n]))))
        m = _upper_nearest(lam, lc)
        omega = float(lam[m].imag)
        q = np.asarray(normalise_eigenvector(jnp.asarray(vecs[:, m])))
        dup = any(abs(o[1] - xc[n]) <= 1e-8 * (1 + abs(xc[n]))
                  and abs(o[2] - omega) <= 1e-6 * (1 + abs(omega)) for o in out)
        if dup:
            continue
        l1 = np.nan
        if lyapunov:
            l1 = float(_first_lyapunov_jit(problem, jnp.asarray(xc[:n]),
                                           jnp.asarray(np.float64(xc[n])),
                                           jnp.asarray(omega), jnp.asarray(q)))
        out.append((i0, float(xc[n]), omega, xc[:n], q, l1, converged, precision))
    return out


def _put_hopfs(special: SpecialPoints, hopfs, max_special: int) -> SpecialPoints:
    """`special` with its Hopf slots (the second block of `max_special`) set to `hopfs`."""
    sl = slice(max_special, 2 * max_special)
    n = special.y.shape[1]
    idx = np.full(max_special, -1)
    pp, om, l1, prec = (np.full(max_special, np.nan) for _ in range(4))
    y = np.full((max_special, n), np.nan)
    q = np.full((max_special, n), np.nan + 0j)
    valid, conv = np.zeros(max_special, bool), np.zeros(max_special, bool)
    for r, (i0, p_h, omega, y_h, q_h, l1_h, ok, pr) in enumerate(hopfs):
        idx[r], pp[r], om[r], y[r], q[r], l1[r] = i0, p_h, omega, y_h, q_h, l1_h
        valid[r], conv[r], prec[r] = True, ok, pr

    def put(a, v):
        return jnp.asarray(a).at[sl].set(jnp.asarray(v, dtype=jnp.asarray(a).dtype))

    return SpecialPoints(
        kind=put(special.kind, np.full(max_special, HOPF)), index=put(special.index, idx),
        p=put(special.p, pp), y=put(special.y, y), omega=put(special.omega, om),
        eigenvector=put(special.eigenvector, q), lyapunov=put(special.lyapunov, l1),
        valid=put(special.valid, valid), converged=put(special.converged, conv),
        precision=put(special.precision, prec))


def _finalize(problem, alg, raw: RawBranch, max_special: int, events: tuple,
              lyapunov: bool = True):
    ev = raw.observed["eigenvalues"]
    n_unst, _ = _unstable_counts(ev)
    valid = jnp.arange(raw.u.shape[0]) < raw.num_points
    special = _locate_all(problem, alg, raw, max_special, events, lyapunov)
    return EquilibriumBranch(
        p=raw.p,
        y=raw.u,
        eigenvalues=ev,
        stable=valid & (n_unst == 0),
        n_unstable=jnp.where(valid, n_unst, -1),
        tangent=raw.tau,
        newton_iterations=raw.num_newton,
        ds=raw.ds,
        num_points=raw.num_points,
        num_steps=raw.num_steps,
        special=special,
        result=raw.result,
    )


_finalize_jit = kernel(_finalize, name="equilibria_finalize")


def _validate(f, y0, params, where, p_span):
    check_float64("continue_equilibria")
    y0 = jnp.asarray(y0)
    if y0.ndim != 1:
        raise ValueError(f"y0 must be a 1-d state vector, got shape {y0.shape}")
    if not jnp.issubdtype(y0.dtype, jnp.floating):
        raise ValueError(f"y0 must be floating point, got dtype {y0.dtype}")
    y0 = jnp.asarray(y0, dtype=float)
    check_finite_tree(y0, "y0")
    check_finite_tree(params, "params")
    p0 = check_lens(params, where)
    try:
        out = jax.eval_shape(lambda: f(jnp.zeros(()), y0, params))
    except Exception as e:  # noqa: BLE001 - re-raised with context
        raise ValueError(f"the vector field failed on (t=0, y0, params): {e!r}") from e
    if not hasattr(out, "shape") or out.shape != y0.shape:
        raise ValueError(
            f"the vector field must return an array of the state's shape {y0.shape}; "
            f"it returned {getattr(out, 'shape', type(out))}"
        )
    if out.dtype != y0.dtype:
        raise ValueError(
            f"the vector field returned dtype {out.dtype} for a {y0.dtype} state; "
            "return float64 (check for float32 constants or x64 being off)"
        )
    p_span = np.asarray(p_span, dtype=float)
    if p_span.shape != (2,) or not np.all(np.isfinite(p_span)) or p_span[0] >= p_span[1]:
        raise ValueError(f"p_span must be (p_min, p_max) with p_min < p_max, got {p_span}")
    if not (p_span[0] <= float(p0) <= p_span[1]):
        raise ValueError(f"the start parameter {float(p0)} lies outside p_span {tuple(p_span)}")
    return y0, p0, jnp.asarray(p_span)


def _problem_scales(f, y0, params, where, p_span):
    """`(u_scale, p_scale)` of the weighted arclength: the span of the parameter, and the size
    of the state or of its change over that span, `max(|y0|, |dy/dp| (p_max - p_min))`
    (max-norms; `dy/dp = -f_y^{-1} f_p` at the start, left out where `f_y` is nearly singular).
    A state that is zero and does not move at the start gets `u_scale = p_scale`, the
    unweighted norm."""
    p_scale = float(p_span[1] - p_span[0])
    y0 = np.asarray(y0, dtype=float)
    size = float(np.max(np.abs(y0), initial=0.0))
    try:
        z0 = jnp.concatenate([jnp.asarray(y0), jnp.asarray(where(params), dtype=float)[None]])

        def g(z):
            p = eqx.tree_at(where, params, z[-1])
            return f(jnp.zeros(()), z[:-1], p)

        jac = np.asarray(jax.jacfwd(g)(z0))
        move = 0.0
        if np.linalg.cond(jac[:, :-1]) < 1e10:  # near a fold dy/dp says nothing of the size
            dydp = np.linalg.solve(jac[:, :-1], -jac[:, -1])
            move = float(np.max(np.abs(dydp), initial=0.0)) * p_scale
    except (np.linalg.LinAlgError, ValueError, TypeError):
        move = 0.0
    u_scale = max(size, move if np.isfinite(move) else 0.0)
    return (u_scale if u_scale > 1e-300 else p_scale), p_scale


def _default_alg(alg, ds, ds_max, ds_min, scales):
    """The user's `algorithm`; or PALC with the step rule from `ds`, `ds_max`, `ds_min`.

    Step lengths the user gives are absolute, in the unweighted norm of `(y, p)`. Left out
    (`None`), the arclength is weighted by the problem's `scales` (see `_problem_scales`), in
    which the defaults `ds = 0.01`, `ds_max = 0.1` are fractions of the span: a branch crosses
    `p_span` in a few tens of steps whatever the units of the state and the parameter.
    `scales=None` (traced inputs) falls back to the unweighted norm with those defaults.
    """
    from ._stepsize import NewtonCountStepSize

    if alg is not None:
        return alg
    scaled = ds is None and ds_max is None and scales is not None
    ds = 0.01 if ds is None else ds
    ds_max = 0.1 if ds_max is None else ds_max
    ds_min = 1e-7 * ds if ds_min is None else ds_min
    stepsize = NewtonCountStepSize(ds=ds, ds_min=ds_min, ds_max=ds_max)
    u_scale, p_scale = scales if scaled else (1.0, 1.0)
    # numpy scalars are traced leaves: runs of one problem at other scales share a kernel.
    return PALC(stepsize=stepsize, u_scale=np.float64(u_scale), p_scale=np.float64(p_scale))


def continue_equilibria(
    f: VectorField,
    y0: Array,
    params: Params,
    where: Lens,
    *,
    p_span,
    ds: float | None = None,
    ds_max: float | None = None,
    ds_min: float | None = None,
    max_steps: int = 200,
    direction: int = 1,
    algorithm: PALC | None = None,
    events=("fold", "hopf", "branch_point"),
    max_special: int = 4,
    callback=None,
    progress: bool = False,
    throw: bool = False,
    checkpoint=None,
    lyapunov: bool = True,
    hopf_locator="auto",
) -> EquilibriumBranch:
    """Follow a branch of equilibria of `y' = f(t, y, params)` in the parameter `where(params)`.

    The run starts at the value that `params` holds, corrects `y0` there, and continues by
    pseudo-arclength (`PALC`) in `direction` until it leaves `p_span`, takes `max_steps`
    steps, or a correction fails with the step at its minimum. Folds (`dp/ds` changes sign),
    Hopf points (a complex pair crosses the imaginary axis) and simple branch points (the
    bordered Jacobian's determinant changes sign) are detected and located on their extended
    systems; Hopf points carry `omega`, the eigenvector and the first Lyapunov coefficient.

    **Arguments:**

    - `f`: the vector field `f(t, y, params)`; `t` is ignored.
    - `y0`: a state near an equilibrium at the start parameter.
    - `params`: a PyTree of float64 arrays.
    - `where`: a lens selecting the scalar continuation parameter, `lambda p: p["mu"]`.
    - `p_span`: `(p_min, p_max)`.
    - `ds`, `ds_max`, `ds_min`: initial, largest and smallest step (used when `algorithm` is
      not given). Given, they are absolute, in the unweighted norm of `(y, p)`. Left out, the
      arclength weights the parameter by the span `p_max - p_min` and the state by its size
      (`max(|y0|, |dy/dp| (p_max - p_min))`), and the steps are fractions of that: `ds = 0.01`,
      `ds_max = 0.1`, `ds_min = 1e-7 ds`, so that a branch crosses `p_span` in a few tens of
      steps whether the state is in metres (1e-3) or of order 10. To set the scales yourself,
      pass `algorithm=PALC(u_scale=..., p_scale=..., stepsize=...)`.
    - `max_steps`: the number of continuation steps attempted.
    - `direction`: `+1` towards increasing `p` first, `-1` towards decreasing.
    - `algorithm`: a `PALC` to set the corrector, step rule and arclength scaling.
    - `events`: the special points to locate.
    - `max_special`: slots per kind of special point.
    - `callback`: `callback(state) -> bool | None` after every step; `True` stops.
    - `progress`: show a progress bar.
    - `throw`: raise `RuntimeError` if the run ended abnormally (minimum step, NaN, a start
      that did not converge) instead of returning the branch with that `result`.
    - `checkpoint`: a path; the run saves itself there after every point and resumes from
      it when restarted (see `continuation`).
    - `lyapunov`: compute first Lyapunov coefficients at Hopf points. They need third
      derivatives of `f`, whose compilation can take minutes for large models or tabulated
      contact; `False` leaves them NaN.
    - `hopf_locator`: how Hopf points are located: "newton" (Newton on the Hopf system
      `(G, A q - i omega q, c^H q - 1)`, whose Jacobian needs the second derivatives
      `d(A q)/du`), "secant" (an Illinois iteration on the crossing pair's real part, each
      iterate a correction of the run's compiled step, then one eigendecomposition for
      `omega` and `q`: first derivatives only, which saves 20 s of compilation on the
      66-state coach), or "auto" (the secant above 20 states, Newton below).

    **Returns:** an `EquilibriumBranch`.

    **Raises:** `ValueError` for bad input (non-finite `y0` or `params`, a lens that does not
    pick a scalar leaf, a vector field of the wrong shape or dtype, no equilibrium near `y0`).
    """
    y0, p0, p_span = _validate(f, y0, params, where, p_span)
    hopf_locator_for(hopf_locator, int(np.shape(y0)[0]))  # a bad name fails before the run
    scales = None
    if algorithm is None and ds is None and ds_max is None:
        scales = _problem_scales(f, y0, params, where, p_span)
    alg = _default_alg(algorithm, ds, ds_max, ds_min, scales)
    problem = EquilibriumProblem(f, params, where)
    raw = run_continuation(
        problem, alg, y0, p0, p_span=p_span, max_steps=max_steps, direction=direction,
        callback=callback, progress=progress, checkpoint=checkpoint,
    )
    if int(raw.num_points) == 0:
        res = np.max(np.abs(np.asarray(f(jnp.zeros(()), y0, params))))
        raise ValueError(
            f"no equilibrium found near y0 at {float(p0)!r}: Newton did not converge "
            f"(|f(y0)|_max = {res:.3g}); start closer to an equilibrium"
        )
    if int(np.shape(y0)[0]) > 20:
        # Large models: compile only the locators of kinds that occur (one locator program
        # per kind set; small models keep one program for every branch).
        present = dict(zip(("fold", "hopf", "branch_point"),
                           (bool(x) for x in _candidates(raw))))
        events = tuple(e for e in events if present.get(e, True))
    else:
        events = tuple(events)
    secant = "hopf" in events and hopf_locator_for(hopf_locator, y0.shape[0]) == "secant"
    if secant:
        events = tuple(e for e in events if e != "hopf")
    branch = _finalize_jit(problem, alg, raw, max_special, events, lyapunov)
    if secant:
        hopfs = _secant_hopfs(problem, alg, raw, jnp.asarray(p_span), max_steps, max_special,
                              lyapunov)
        branch = eqx.tree_at(lambda b: b.special, branch,
                             _put_hopfs(branch.special, hopfs, max_special))
    k = int(branch.num_points)
    branch = _trim(branch, k)
    raise_if(throw, branch.result, "continue_equilibria: the run ended abnormally",
             ok=_STOPPED_OK)
    return branch


def _trim(branch: EquilibriumBranch, k: int) -> EquilibriumBranch:
    rows = ("p", "y", "eigenvalues", "stable", "n_unstable", "tangent", "newton_iterations",
            "ds")
    return eqx.tree_at(
        lambda b: [getattr(b, r) for r in rows], branch,
        [getattr(branch, r)[:k] for r in rows],
    )


def continue_equilibria_scan(
    f: VectorField,
    y0: Array,
    params: Params,
    where: Lens,
    *,
    p_span,
    ds: float | None = None,
    ds_max: float | None = None,
    ds_min: float | None = None,
    max_steps: int = 200,
    direction: int = 1,
    algorithm: PALC | None = None,
    events=("fold", "hopf", "branch_point"),
    max_special: int = 4,
    lyapunov: bool = True,
) -> EquilibriumBranch:
    """The traced twin of `continue_equilibria`, for `jax.jit` and `jax.vmap`.

    Same arguments (no callback, progress or input checks on traced values; the default step
    lengths are scaled to the problem when `y0`, `params` and `p_span` are concrete, and
    unweighted, `ds = 0.01`, `ds_max = 0.1`, when they are traced); the arrays have
    `max_steps + 1` rows, NaN past `num_points`. Use it to vmap whole branches over a
    parameter: `jax.vmap(lambda k: continue_equilibria_scan(f, y0, set(params, k), ...))`.
    """
    scales = None
    if algorithm is None and ds is None and ds_max is None:
        leaves = jax.tree_util.tree_leaves((y0, params, p_span))
        if not any(isinstance(x, jax.core.Tracer) for x in leaves):
            # The same defaults as `continue_equilibria` when the inputs are concrete.
            scales = _problem_scales(f, y0, params, where, np.asarray(p_span, dtype=float))
    alg = _default_alg(algorithm, ds, ds_max, ds_min, scales)
    problem = EquilibriumProblem(f, params, where)
    y0 = jnp.asarray(y0, dtype=float)
    p0 = jnp.asarray(where(params), dtype=float)
    raw = run_continuation_scan(
        problem, alg, y0, p0, p_span=jnp.asarray(p_span, dtype=float), max_steps=max_steps,
        direction=direction,
    )
    return _finalize(problem, alg, raw, max_special, tuple(events), lyapunov)
