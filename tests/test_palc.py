"""Pseudo-arclength continuation of equilibria against exact answers."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import (
    BRATU_FOLD,
    bratu_field,
    bratu_fold_discrete,
    fold_field,
    pitchfork_field,
    transcritical_field,
)

import railjax as rj


def mu_lens(p):
    return p["mu"]


def test_fold_normal_form_both_folds():
    br = rj.continue_equilibria(
        fold_field, jnp.array([-2.0]), {"mu": jnp.array(-1.0)}, mu_lens, p_span=(-1.0, 1.0),
        ds=0.05, ds_max=0.2,
    )
    assert br.result == rj.RESULTS.reached_p_max
    # Every stored point solves p + u - u^3/3 = 0.
    res = br.p + br.y[:, 0] - br.y[:, 0] ** 3 / 3
    assert np.max(np.abs(res)) < 1e-9
    folds = br.fold_points()
    assert [f.kind for f in folds] == ["fold", "fold"]
    # Along the S-curve from the lower branch: first the fold at p = 2/3 (u = -1), then
    # the one at p = -2/3 (u = +1).
    assert abs(folds[0].p - 2 / 3) < 1e-10 and abs(folds[0].y[0] + 1) < 1e-8
    assert abs(folds[1].p + 2 / 3) < 1e-10 and abs(folds[1].y[0] - 1) < 1e-8
    assert all(f.converged for f in folds)
    # Stability: f_u = 1 - u^2 < 0 on |u| > 1 only.
    expect_stable = np.abs(br.y[:, 0]) > 1
    near = np.abs(np.abs(br.y[:, 0]) - 1) < 1e-6
    assert np.all(br.stable[~near] == expect_stable[~near])
    assert len([s for s in br.special_points if s.kind == "branch_point"]) == 0


def test_stability_bookkeeping_recomputed():
    """Recompute each stored point's spectrum from scratch and compare (BifurcationKit-style)."""
    br = rj.continue_equilibria(
        fold_field, jnp.array([-2.0]), {"mu": jnp.array(-1.0)}, mu_lens, p_span=(-1.0, 1.0),
        ds=0.05, ds_max=0.2,
    )
    for k in range(len(br.p)):
        jac = jax.jacfwd(lambda y: fold_field(0.0, y, {"mu": br.p[k]}))(br.y[k])
        ev = np.linalg.eigvals(np.asarray(jac))
        np.testing.assert_allclose(np.sort(ev.real), np.sort(br.eigenvalues[k].real), atol=1e-9)
        assert bool(br.stable[k]) == bool(np.all(ev.real < 0))


@pytest.mark.parametrize("direction", [1, -1])
def test_pitchfork_branch_point(direction):
    p0 = -0.5 if direction == 1 else 0.5
    br = rj.continue_equilibria(
        pitchfork_field, jnp.array([0.0]), {"mu": jnp.array(p0)}, mu_lens,
        p_span=(-0.6, 0.6), ds=0.07, ds_max=0.1, direction=direction,
    )
    bps = [s for s in br.special_points if s.kind == "branch_point"]
    assert len(bps) == 1
    assert abs(bps[0].p) < 1e-10 and abs(bps[0].y[0]) < 1e-10 and bps[0].converged
    assert not any(s.kind == "fold" for s in br.special_points)


def test_transcritical_branch_point_on_nontrivial_branch():
    # Follow u = p (the non-trivial branch) through the crossing with u = 0 at p = 0.
    br = rj.continue_equilibria(
        transcritical_field, jnp.array([-0.5, 0.0]), {"mu": jnp.array(-0.5)}, mu_lens,
        p_span=(-0.6, 0.6), ds=0.05, ds_max=0.1,
    )
    np.testing.assert_allclose(br.y[:, 0], br.p, atol=1e-9)
    bps = [s for s in br.special_points if s.kind == "branch_point"]
    assert len(bps) == 1 and abs(bps[0].p) < 1e-10
    # Exchange of stability: u = p is unstable for p < 0 (f_u = p - 2u = -p > 0).
    assert not np.any(br.stable[br.p < -1e-3]) and np.all(br.stable[br.p > 1e-3])


def test_bratu_fold_n50():
    n = 50
    br = rj.continue_equilibria(
        bratu_field, jnp.zeros(n), {"lam": jnp.array(0.1)}, lambda p: p["lam"],
        p_span=(0.05, 4.0), ds=0.2, ds_max=1.0, max_steps=200,
        algorithm=None,
    )
    folds = br.fold_points()
    assert len(folds) == 1
    lam_fold = folds[0].p
    # Independent oracle: shooting on the discrete recurrence (scipy), and the continuous
    # fold lam* = 3.5138 approached to O(h^2).
    assert abs(lam_fold - bratu_fold_discrete(n)) < 1e-9
    assert abs(lam_fold - BRATU_FOLD) < 5e-3
    # After the fold the branch returns to small lambda on the upper (unstable) branch.
    assert br.result == rj.RESULTS.reached_p_min
    assert np.all(br.stable[: folds[0].index]) and not np.any(br.stable[folds[0].index + 2:])


def test_point_tangent_and_bordered_determinant_from_one_factorisation():
    # `PALC._point` takes both from the LU of [G_z; (W tau_old)^T] (matrix determinant
    # lemma): against a direct solve and numpy's determinant of [G_z; (W tau)^T].
    rng = np.random.default_rng(0)

    class _Problem:
        def observe(self, u, p, jac_u):
            return {}

    for m in (1, 3, 10, 40):
        jac = rng.standard_normal((m, m + 1))
        w = rng.uniform(0.5, 2.0, m + 1)
        tau_old = rng.standard_normal(m + 1)
        tau, _, tests = rj.PALC()._point(_Problem(), None, None, jnp.asarray(jac),
                                         jnp.asarray(tau_old), jnp.asarray(w))
        a = np.vstack([jac, w * tau_old])
        t = np.linalg.solve(a, np.eye(m + 1)[m])
        np.testing.assert_allclose(np.asarray(tau), t / np.sqrt(np.sum(w * t * t)),
                                   rtol=1e-12, atol=1e-14)
        sign, logdet = np.linalg.slogdet(np.vstack([jac, w * np.asarray(tau)]))
        assert abs(float(tests[1]) - sign * np.exp(logdet / (m + 1))) < 1e-12 * np.exp(
            logdet / (m + 1))
        assert float(tests[0]) == float(tau[-1])


def circle_field(t, y, params):
    # Equilibria on the unit circle u^2 + mu^2 = 1.
    return jnp.stack([y[0] ** 2 + params["mu"] ** 2 - 1.0])


@pytest.mark.parametrize("degrees", [60.0, 75.0])
def test_tangent_off_the_branch_is_replaced_by_the_chord(degrees):
    # A tangent `degrees` off the branch (as a Jacobian of limited accuracy gives at a
    # nearly singular point): every step converges on the circle `tan(angle) |ds|` from
    # its predictor, beyond `max_correction |ds|`, however short. The second such step in
    # proportion replaces the tangent by the chord to its converged point, and the run
    # goes on along the circle.
    problem = rj.continuation.EquilibriumProblem(circle_field, {"mu": jnp.asarray(0.0)},
                                                 mu_lens)
    alg = rj.PALC(stepsize=rj.NewtonCountStepSize(ds=0.05, ds_max=0.1))
    state = alg.start(problem, jnp.asarray([1.0]), jnp.asarray(0.0), jnp.asarray(1.0))
    state = alg.step(problem, state, jnp.asarray([-2.0, 2.0]), 100)  # corrects the start
    assert bool(state.accepted) and abs(float(state.u[0]) - 1.0) < 1e-12
    # At (1, 0) the branch runs along +mu; turn the tangent towards -u by `degrees`.
    a = np.radians(degrees)
    state = eqx.tree_at(lambda s: s.tau, state, jnp.asarray([-np.sin(a), np.cos(a)]))
    rejected = 0
    for _ in range(4):
        state = alg.step(problem, state, jnp.asarray([-2.0, 2.0]), 100)
        if bool(state.accepted):
            break
        rejected += 1
    assert bool(state.accepted) and rejected == 2
    u, mu = float(state.u[0]), float(state.p)
    assert abs(u * u + mu * mu - 1.0) < 1e-10 and mu > 0 and u > 0
    # The tangent at the accepted point is the circle's again (its Jacobian's).
    np.testing.assert_allclose(np.asarray(state.tau), [-mu, u], atol=1e-8)
    # Without the chord (max_correction so large that nothing is far) the same steps are
    # accepted at once: the replacement changes nothing where the test never fires.
    wide = eqx.tree_at(lambda al: al.max_correction, alg, 10.0)
    s2 = alg.step(problem, alg.start(problem, jnp.asarray([1.0]), jnp.asarray(0.0),
                                     jnp.asarray(1.0)), jnp.asarray([-2.0, 2.0]), 100)
    s2 = eqx.tree_at(lambda s: s.tau, s2, jnp.asarray([-np.sin(a), np.cos(a)]))
    s2 = wide.step(problem, s2, jnp.asarray([-2.0, 2.0]), 100)
    assert bool(s2.accepted) and float(s2.far_ratio) == 0.0
