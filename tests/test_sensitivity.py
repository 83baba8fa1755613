"""Monodromies from the variational equations with coloured Jacobians (`variational_flow`)."""

import diffrax as dfx
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
from helpers import hopf_cartesian, subcritical_cycle, subcritical_params

import railjax as rj
from railjax.periodic import CycleProblem, JacobianSparsity, PoincareSection, detect_sparsity
from railjax.periodic._sensitivity import variational_flow

TIGHT = rj.Flow(dfx.Tsit5(), rtol=1e-12, atol=1e-14)
SECTION = PoincareSection(index=1, value=0.0, direction=1)  # v = 0 crossed upwards at x = r


def _valid(sp: JacobianSparsity) -> bool:
    # No two columns of one colour share a nonzero row.
    for c in range(sp.num_colors):
        cols = sp.pattern[:, sp.colors == c]
        if np.any(cols.sum(axis=1) > 1):
            return False
    return True


def test_colouring_of_simple_patterns():
    n = 9
    assert JacobianSparsity(np.eye(n, dtype=bool)).num_colors == 1
    assert JacobianSparsity(np.ones((n, n), dtype=bool)).num_colors == n
    tri = np.abs(np.subtract.outer(np.arange(n), np.arange(n))) <= 1
    assert JacobianSparsity(tri).num_colors == 3
    rng = np.random.default_rng(3)
    for _ in range(5):
        pat = rng.random((40, 40)) < 0.08
        sp = JacobianSparsity(pat)
        assert _valid(sp)
        # Greedy colouring needs at most (max conflicts of a column) + 1 colours.
        conflicts = ((pat.T.astype(int) @ pat.astype(int)) > 0).sum(axis=1) - 1
        assert sp.num_colors <= conflicts.max() + 1
        jac = np.where(pat, rng.standard_normal(pat.shape), 0.0)
        np.testing.assert_allclose(sp.decompress(jnp.asarray(jac @ sp.seeds().T)), jac,
                                   rtol=0, atol=1e-15)
        # The row-compressed product `J @ phi` without `J`, against numpy's dense one.
        phi = rng.standard_normal((40, 41))
        assert 2 * sp.max_row_nonzeros <= 40  # the sparse path, not the dense fallback
        np.testing.assert_allclose(sp.matmul(jnp.asarray(jac @ sp.seeds().T), jnp.asarray(phi)),
                                   jac @ phi, rtol=0, atol=1e-13)
    # A bipartite column graph (each row couples one column of a set A to one of a set B)
    # takes exactly two colours: DSATUR is exact on bipartite graphs (Brelaz, 1979), where
    # the largest-first order alone needs three or more on about half of these patterns.
    for _ in range(20):
        edges = [(i, 12 + j) for i in range(12) for j in range(12) if rng.random() < 0.2]
        m = max(24, len(edges))
        pat = np.zeros((m, m), dtype=bool)
        for row, (i, j) in enumerate(edges):
            pat[row, [i, j]] = True
        sp = JacobianSparsity(pat)
        assert _valid(sp) and sp.num_colors == 2
    # Rows of very different counts (an arrow: 1, 0 and 15 nonzeros) are grouped by their
    # counts, each group padded to its widest row: the same product, with at most half a
    # row's entries of padding (one width for all rows would pad to 15 a row).
    arrow = np.eye(40, dtype=bool)
    arrow[5] = False
    arrow[[0, 17, 33], :15] = True
    sp = JacobianSparsity(arrow)
    groups, back = sp._slots()
    slots = sum(cols.size for _, cols, _, _ in groups)
    assert slots <= 1.5 * arrow.sum() + 40 and slots < 40 * 15 / 3
    assert sorted(np.concatenate([rows for rows, _, _, _ in groups])) == list(range(40))
    jac = np.where(arrow, rng.standard_normal(arrow.shape), 0.0)
    phi = rng.standard_normal((40, 41))
    np.testing.assert_allclose(sp.matmul(jnp.asarray(jac @ sp.seeds().T), jnp.asarray(phi)),
                               jac @ phi, rtol=0, atol=1e-13)
    # A row denser than half the columns takes the dense product: the same numbers.
    dense_row = np.eye(6, dtype=bool)
    dense_row[2] = True
    sp = JacobianSparsity(dense_row)
    jac = np.where(dense_row, rng.standard_normal((6, 6)), 0.0)
    phi = rng.standard_normal((6, 7))
    np.testing.assert_allclose(sp.matmul(jnp.asarray(jac @ sp.seeds().T), jnp.asarray(phi)),
                               jac @ phi, rtol=0, atol=1e-13)
    empty = JacobianSparsity(np.zeros((3, 3), dtype=bool))  # a field independent of y
    assert np.all(np.asarray(empty.matmul(jnp.zeros((3, 1)), jnp.ones((3, 4)))) == 0.0)
    assert JacobianSparsity(tri) == JacobianSparsity(tri.copy())
    assert hash(JacobianSparsity(tri)) == hash(JacobianSparsity(tri.copy()))
    with pytest.raises(ValueError, match="square"):
        JacobianSparsity(np.ones((3, 4), dtype=bool))


def _sparse_matrix(n, seed):
    rng = np.random.default_rng(seed)
    a = np.where(rng.random((n, n)) < 0.12, rng.standard_normal((n, n)), 0.0)
    return a - 2.0 * np.eye(n)


def _linear_field(t, y, par):
    return par["p"] * (par["a"] @ y)


def _linear_problem():
    """`y' = p A y` for a sparse stable `A` (25 states), `p = 0.7`: `(a, y0, params, f, sp)`."""
    a = _sparse_matrix(25, 0)
    y0 = jnp.asarray(np.random.default_rng(1).standard_normal(25))
    params = {"p": jnp.asarray(0.7), "a": jnp.asarray(a)}
    return a, y0, params, _linear_field, JacobianSparsity(a != 0)


def test_variational_flow_is_the_matrix_exponential():
    # y' = p A y: Phi = expm(p A T), dy(T)/dp = T A expm(p A T) y0 (A commutes with expm).
    a, y0, params, f, sp = _linear_problem()
    n = a.shape[0]
    assert sp.num_colors < n // 2
    t1 = jnp.asarray(1.3)
    y1, phi, dp = jax.jit(lambda y: variational_flow(TIGHT, f, y, params, lambda q: q["p"],
                                                     t1, sp))(y0)
    e = scipy.linalg.expm(0.7 * 1.3 * a)
    np.testing.assert_allclose(phi, e, rtol=0, atol=1e-10)
    np.testing.assert_allclose(y1, e @ np.asarray(y0), rtol=0, atol=1e-10)
    np.testing.assert_allclose(dp, 1.3 * a @ e @ np.asarray(y0), rtol=0, atol=1e-10)


def test_variational_flow_on_a_coarser_frozen_grid():
    # The same linear field: on the adaptive flow's own grid the variational equations
    # give its adaptive result; on that 1e-10 grid with every 2.5th step end kept
    # (`coarser_grid`, the stride `jacobian_stride_for` picks for 100x looser) the error
    # is about that of the adaptive flow at 100x the tolerance, not the fine grid's.
    from railjax.periodic._cycle_branch import jacobian_stride_for
    from railjax.periodic._shooting import coarser_grid

    a, y0, params, f, sp = _linear_problem()
    t1 = jnp.asarray(1.3)
    fine = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12, max_steps=4096)
    loose = rj.Flow(dfx.Tsit5(), rtol=1e-8, atol=1e-10, max_steps=4096)
    stride = jacobian_stride_for(fine, loose)
    assert stride == pytest.approx(100 ** 0.2, rel=1e-12)
    assert jacobian_stride_for(fine, fine) is None
    assert jacobian_stride_for(fine, rj.Flow(dfx.Dopri8(), rtol=1e-8, atol=1e-10)) is None
    e = scipy.linalg.expm(0.7 * 1.3 * a)
    where = lambda q: q["p"]  # noqa: E731
    grid = fine.step_grid(f, y0, params, t1)
    n_fine = int(jnp.sum(grid < 1.0))
    coarse = coarser_grid(grid, stride)
    n_coarse = int(jnp.sum(coarse < 1.0))
    assert coarse.shape == grid.shape and float(coarse[n_coarse]) == 1.0
    assert abs(n_coarse - n_fine / stride) <= 1.5
    np.testing.assert_array_equal(np.asarray(coarse[:4]),
                                  np.asarray(grid)[[0, 3, 5, 8]])  # round(2.51 k)

    def phi(flow, g=None):
        return np.asarray(jax.jit(lambda y: variational_flow(flow, f, y, params, where, t1,
                                                             sp, grid=g)[1])(y0))

    np.testing.assert_allclose(phi(fine, grid), phi(fine), rtol=0, atol=1e-13)
    err_fine = np.max(np.abs(phi(fine, grid) - e))
    err_coarse = np.max(np.abs(phi(fine, coarse) - e))
    err_loose = np.max(np.abs(phi(loose) - e))
    assert err_fine < err_coarse < 10 * err_loose
    assert err_coarse > 10 * err_fine
    # A failed grid (NaN) gives NaN, as a failed adaptive flow does.
    assert np.all(np.isnan(phi(fine, jnp.full_like(grid, jnp.nan))))


def test_variational_rk4_is_fourth_order_and_keeps_the_primal():
    # y' = p A y on uniform grids of 20, 40 and 80 steps: the RK4 sensitivity converges to
    # expm(p A T) at order 4 (error ratio 16 per halving), dy(T)/dp to T A expm(p A T) y0,
    # and y(T) is the flow's own method on the grid (Tsit5, as `flow_on_grid`).
    a, y0, params, f, sp = _linear_problem()
    t1 = jnp.asarray(1.3)
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12, max_steps=128)
    e = scipy.linalg.expm(0.7 * 1.3 * a)
    dp_exact = 1.3 * a @ e @ np.asarray(y0)
    where = lambda q: q["p"]  # noqa: E731
    run = jax.jit(lambda y, g: variational_flow(flow, f, y, params, where, t1, sp, grid=g,
                                                scheme="rk4"))
    errors = []
    for steps in (20, 40, 80):
        grid = jnp.concatenate([jnp.linspace(0.0, 1.0, steps + 1),
                                jnp.ones((128 - steps,))])
        y1, phi, dp = run(y0, grid)
        primal = flow.flow_on_grid(f, y0, params, t1, grid)
        np.testing.assert_allclose(y1, primal, rtol=0, atol=1e-13)
        errors.append((np.max(np.abs(np.asarray(phi) - e)),
                       np.max(np.abs(np.asarray(dp) - dp_exact))))
    errors = np.asarray(errors)
    ratios = errors[:-1] / errors[1:]
    assert np.all((ratios > 12) & (ratios < 20)), ratios
    assert errors[-1, 0] < 1e-7
    # "rk4x2" halves each step: on a linear field (its Jacobian independent of y) its Phi
    # is RK4's on the twice finer grid; dy/dp (the field's df/dp = A y at the dense
    # output's states) as accurate as there; y still the flow's own on the given grid.
    run2 = jax.jit(lambda y, g: variational_flow(flow, f, y, params, where, t1, sp, grid=g,
                                                 scheme="rk4x2"))
    coarse = jnp.concatenate([jnp.linspace(0.0, 1.0, 21), jnp.ones((108,))])
    finer = jnp.concatenate([jnp.linspace(0.0, 1.0, 41), jnp.ones((88,))])
    y2, phi2, dp2 = run2(y0, coarse)
    _, phi1, _ = run(y0, finer)
    np.testing.assert_allclose(phi2, phi1, rtol=0, atol=1e-13)
    assert np.max(np.abs(np.asarray(dp2) - dp_exact)) < 2 * errors[1, 1]
    np.testing.assert_allclose(y2, flow.flow_on_grid(f, y0, params, t1, coarse), rtol=0,
                               atol=1e-13)
    # A failed grid gives NaN; the scheme needs a grid and a known name.
    assert np.all(np.isnan(run(y0, jnp.full((129,), jnp.nan))[1]))
    with pytest.raises(ValueError, match="grid"):
        variational_flow(flow, f, y0, params, where, t1, sp, scheme="rk4")
    with pytest.raises(ValueError, match="scheme"):
        variational_flow(flow, f, y0, params, where, t1, sp, scheme="rk5")
    with pytest.raises(ValueError, match="variational_scheme"):
        CycleProblem(f, params, where, SECTION, flow, variational_scheme="euler")


def forced_field(t, y, params):
    """The subcritical normal form driving 20 decaying states (block lower triangular).

    The cycles of the first two states are those of `hopf_cartesian`; state `2 + k` decays
    at rate `1 + k / 4` and is forced by `x v` (k even) or by the state before it, so on a
    cycle it oscillates too. The monodromy is block triangular: its eigenvalues are the
    planar cycle's (1 and `exp(T (4 r^2 - 4 r^4))`) and `exp(-(1 + k / 4) T)`.
    """
    head = hopf_cartesian(t, y[:2], params)
    z = y[2:]
    rates = 1.0 + jnp.arange(z.shape[0]) / 4.0
    prev = jnp.concatenate([(y[0] * y[1])[None], z[:-1]])
    drive = jnp.where(jnp.arange(z.shape[0]) % 2 == 0, y[0] * y[1], 0.5 * prev ** 2)
    return jnp.concatenate([head, -rates * z + drive])


def _forced_cycle(mu):
    ex = subcritical_cycle(mu, "stable")
    params = subcritical_params(mu)
    # Integrate the driven states onto their periodic response from the planar cycle.
    y = jnp.concatenate([jnp.asarray([ex["r"], 0.0]), jnp.zeros(20)])
    y = TIGHT.flow(forced_field, y, params, 30 * ex["period"])
    return ex, params, y


def test_sparse_and_dense_shooting_jacobians_agree_on_an_exact_cycle():
    mu = -0.5
    ex, params, y = _forced_cycle(mu)
    section = PoincareSection(index=1, value=0.0, direction=1)
    states = np.asarray(y)[None] + 1e-3 * np.random.default_rng(0).standard_normal((8, 22))
    sp = detect_sparsity(forced_field, params, states)
    assert sp is not None and sp.num_colors <= 4
    u = jnp.concatenate([y, jnp.asarray([ex["period"]])])
    p = jnp.asarray(mu)
    where = lambda q: q["mu"]  # noqa: E731
    dense = CycleProblem(forced_field, params, where, section, TIGHT)
    sparse = CycleProblem(forced_field, params, where, section, TIGHT, jacobian_sparsity=sp)
    both = eqx.filter_jit(lambda prob, u, p: prob.residual_and_jacobian(u, p))
    rd, jd = both(dense, u, p)
    rs, js = both(sparse, u, p)
    assert np.max(np.abs(rd)) < 1e-9  # an exact cycle (the driven states converged)
    np.testing.assert_allclose(rs, rd, rtol=0, atol=1e-13)
    np.testing.assert_allclose(js, jd, rtol=0, atol=1e-8)
    mu_sparse = np.sort(np.abs(np.linalg.eigvals(np.asarray(js[:22, :22]) + np.eye(22))))
    rates = 1.0 + np.arange(20) / 4.0
    exact = np.sort(np.concatenate([[1.0, ex["multiplier"]], np.exp(-rates * ex["period"])]))
    np.testing.assert_allclose(mu_sparse, exact, rtol=1e-9, atol=1e-12)


def test_detect_sparsity_refuses_a_pattern_that_the_check_states_break():
    # A coupling that exists only for y0 > 0: sampled at y0 < 0 it is invisible, and the
    # check at y0 > 0 must catch it instead of returning a pattern that drops it.
    def f(t, y, par):
        return -y + jnp.where(y[0] > 0, y[0] * y[5], 0.0) * jnp.eye(8)[3]

    rng = np.random.default_rng(0)
    below = -1.0 - rng.random((6, 8))
    above = 1.0 + rng.random((6, 8))
    assert detect_sparsity(f, {}, below, check_states=below[::-1]) is not None
    assert detect_sparsity(f, {}, below, check_states=above) is None


@pytest.mark.parametrize("scheme", ["stages", "rk4", "rk4x2"])
def test_continue_cycles_auto_takes_the_coloured_jacobians(scheme):
    # 22 states, the planar subcritical problem driving 20 more: the fold of cycles is the
    # exact mu = -1 of the planar problem (the driven states do not feed back).
    params = subcritical_params(-0.5)
    mu_lens = lambda q: q["mu"]  # noqa: E731
    ex, _, y = _forced_cycle(-0.5)
    cycle = rj.find_cycle(forced_field, y, params, flow=TIGHT, section=SECTION,
                          period_guess=float(ex["period"]))
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)
    cb = rj.continue_cycles(forced_field, cycle, params, mu_lens, p_span=(-1.2, -0.2),
                            flow=flow, max_steps=40, direction=-1, events=("fold",),
                            variational_scheme=scheme)
    assert cb.jacobian_sparsity is not None and cb.jacobian_sparsity.num_colors <= 4
    (fold,) = cb.fold_points()
    assert fold.converged and abs(fold.p - (-1.0)) < 1e-8
    # The multipliers along the branch (from the coloured Jacobians at the looser Jacobian
    # flow, rtol 1e-8): the planar cycle's radial one and the driven states' exp(-rate T).
    k = 1  # next to the start, on the stable branch
    r2 = 1.0 + np.sqrt(1.0 + float(cb.p[k]))
    period = float(cb.period[k])
    rates = 1.0 + np.arange(20) / 4.0
    exact = np.sort(np.concatenate([[1.0, np.exp(period * (4 * r2 - 4 * r2 * r2))],
                                    np.exp(-rates * period)]))
    got = np.sort(np.abs(np.asarray(cb.multipliers[k])))
    if scheme == "stages":
        # The exact derivative of the strided grid's Tsit5 map (4e-9 off here).
        np.testing.assert_allclose(got, exact, rtol=1e-6, atol=1e-12)
    elif scheme == "rk4":
        # RK4 on the sensitivity, O(h^4), on the frozen grid's every 2.5th step: 1e-6
        # relative for the leading multipliers (6e-8 for the trivial one, against 4e-9
        # with "stages"); the strongly damped ones 7e-4 relative but 2e-10 in absolute
        # value, which is what stability depends on (the distance from |mu| = 1).
        np.testing.assert_allclose(got[-4:], exact[-4:], rtol=2e-6, atol=0)
        np.testing.assert_allclose(got[:-4], exact[:-4], rtol=0, atol=1e-9)
    else:
        # Two RK4 steps in each: 16x smaller truncation error (leading 6e-8, damped 1e-11).
        np.testing.assert_allclose(got[-4:], exact[-4:], rtol=2e-7, atol=0)
        np.testing.assert_allclose(got[:-4], exact[:-4], rtol=0, atol=1e-10)


def test_jacobian_sparsity_bad_input():
    params = subcritical_params(-0.5)
    ex, _, y = _forced_cycle(-0.5)
    cycle = rj.find_cycle(forced_field, y, params, flow=TIGHT, section=SECTION,
                          period_guess=float(ex["period"]))
    with pytest.raises(ValueError, match="jacobian_sparsity"):
        rj.continue_cycles(forced_field, cycle, params, lambda q: q["mu"], p_span=(-1.2, -0.2),
                           max_steps=2, jacobian_sparsity="sparse")
    with pytest.raises(ValueError, match="variational_scheme"):
        rj.continue_cycles(forced_field, cycle, params, lambda q: q["mu"], p_span=(-1.2, -0.2),
                           max_steps=2, variational_scheme="euler")
    with pytest.raises(ValueError, match="for 3 states"):
        rj.continue_cycles(forced_field, cycle, params, lambda q: q["mu"], p_span=(-1.2, -0.2),
                           max_steps=2, jacobian_sparsity=JacobianSparsity(np.eye(3, dtype=bool)))


def test_the_coarse_chord_lands_on_the_fine_residual_of_exact_cycles():
    # 22 states: `continue_cycles` freezes the step grid and takes the coloured Jacobians on
    # every 2.5th step; `Chord.coarse` then iterates on the shooting residual on that coarse
    # grid first. The points must still be cycles of the fine flow: the planar radius obeys
    # (r^2 - 1)^2 = 1 + mu on both branches and the period is 2 pi / (1 + 0.1 r^2).
    from railjax.periodic._shooting import coarser_grid

    params = subcritical_params(-0.5)
    mu_lens = lambda q: q["mu"]  # noqa: E731
    ex, _, y = _forced_cycle(-0.5)
    cycle = rj.find_cycle(forced_field, y, params, flow=TIGHT, section=SECTION,
                          period_guess=float(ex["period"]))
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)
    coarse_counts = []
    cb = rj.continue_cycles(forced_field, cycle, params, mu_lens, p_span=(-1.2, -0.2),
                            flow=flow, max_steps=16, direction=-1, events=(),
                            callback=lambda s: coarse_counts.append(int(s.num_coarse)))
    assert sum(coarse_counts) > 0  # the coarse level was used
    k = int(cb.num_points)
    r2 = np.asarray(cb.y0[:k, 0]) ** 2
    mu = np.asarray(cb.p[:k])
    assert mu.min() < -0.9  # the run got near the fold
    # At the fine flow's accuracy: points of the coarse residual alone are 1e-8 off here.
    np.testing.assert_allclose((r2 - 1.0) ** 2, 1.0 + mu, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.asarray(cb.period[:k]), 2 * np.pi / (1 + 0.1 * r2),
                               rtol=0, atol=1e-9)
    # The amplitudes, integrated on each point's frozen grid: the planar orbit is a circle,
    # max |x| = r.
    np.testing.assert_allclose(np.asarray(cb.amplitude[:k, 0]), np.sqrt(r2), rtol=0,
                               atol=1e-9)

    # The coarse problem is the residual on the Jacobians' grid.
    sp = cb.jacobian_sparsity
    jflow = rj.Flow(dfx.Tsit5(), rtol=1e-8, atol=1e-10)
    problem = rj.periodic.CycleProblem(forced_field, params, mu_lens, SECTION, flow,
                                       jacobian_flow=jflow, jacobian_sparsity=sp,
                                       frozen_grid=True, jacobian_stride=2.5)
    u = jnp.concatenate([cycle.y0, cycle.period[None]])
    p = jnp.asarray(-0.5)
    frozen = problem.freeze(u, p)
    assert problem.coarse() is None  # no grid before `freeze`
    coarse = frozen.coarse()
    grid = coarser_grid(frozen.grid, 2.5)
    np.testing.assert_array_equal(np.asarray(coarse.grid), np.asarray(grid))
    on_grid = flow.flow_on_grid(forced_field, cycle.y0, params, cycle.period, grid)
    np.testing.assert_allclose(np.asarray(coarse.residual(u, p)[:-1]),
                               np.asarray(on_grid - cycle.y0), rtol=0, atol=1e-15)
    # The coarse grid is a looser integration: its residual is small, not round-off.
    fine_res = float(jnp.max(jnp.abs(frozen.residual(u, p))))
    coarse_res = float(jnp.max(jnp.abs(coarse.residual(u, p))))
    assert fine_res < 1e-9 and 1e-12 < coarse_res < 1e-6
    # Its `residual_and_jacobian` is the variational solve alone: the fine problem's
    # Jacobian, and the coarse residual from the same solve's end point.
    res_c, jac_c = coarse.residual_and_jacobian(u, p)
    np.testing.assert_array_equal(np.asarray(jac_c),
                                  np.asarray(frozen.residual_and_jacobian(u, p)[1]))
    np.testing.assert_allclose(np.asarray(res_c), np.asarray(coarse.residual(u, p)),
                               rtol=0, atol=1e-15)
    # The fine level's fallback: the Jacobians on the whole grid are the exact derivative
    # of the fine residual (the derivative of the discrete flow map at frozen steps, which
    # jacfwd through the same integration gives), and its residual the fine one.
    whole = frozen.coarse(whole=True)
    res_w, jac_w = whole.residual_and_jacobian(u, p)
    z = jnp.concatenate([u, p[None]])
    exact = jax.jacfwd(lambda zz: frozen.residual(zz[:-1], zz[-1]))(z)
    np.testing.assert_allclose(np.asarray(jac_w), np.asarray(exact), rtol=0,
                               atol=1e-9 * float(jnp.max(jnp.abs(exact))))
    np.testing.assert_allclose(np.asarray(res_w), np.asarray(frozen.residual(u, p)),
                               rtol=0, atol=1e-15)
    # The amplitude on the frozen grid is the adaptive integration's (the same steps but for
    # the rejected ones).
    from railjax.periodic._shooting import orbit_amplitude

    amp_grid = orbit_amplitude(flow, forced_field, cycle.y0, cycle.period, params,
                               grid=frozen.grid)
    amp = orbit_amplitude(flow, forced_field, cycle.y0, cycle.period, params)
    np.testing.assert_allclose(np.asarray(amp_grid), np.asarray(amp), rtol=1e-9, atol=1e-12)
    assert np.all(np.isnan(np.asarray(orbit_amplitude(
        flow, forced_field, cycle.y0, cycle.period, params,
        grid=jnp.full_like(frozen.grid, jnp.nan)))))
    # A correction from a guess (the start of a branch) takes the Jacobians on the whole
    # grid: its iterates may leave the orbit the grid was made for.
    started = problem.freeze(u, p, True)
    np.testing.assert_array_equal(np.asarray(started.jacobian_grid), np.asarray(frozen.grid))
    np.testing.assert_array_equal(np.asarray(frozen.jacobian_grid), np.asarray(grid))
