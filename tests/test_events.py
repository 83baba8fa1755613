"""Hopf detection, location, frequency, eigenvector and first Lyapunov coefficient."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import hopf_cartesian, subcritical_params, supercritical_params

import railjax as rj


def mu_lens(p):
    return p["mu"]


@pytest.mark.parametrize(
    "params, c_re", [(subcritical_params(-0.5), 2.0), (supercritical_params(-0.5), -1.0)]
)
def test_hopf_normal_forms(params, c_re):
    br = rj.continue_equilibria(
        hopf_cartesian, jnp.array([0.0, 0.0]), params, mu_lens, p_span=(-0.5, 0.5), ds=0.07,
        ds_max=0.1,
    )
    hopfs = br.hopf_points()
    assert len(hopfs) == 1
    h = hopfs[0]
    assert h.converged and abs(h.p) < 1e-10 and np.max(np.abs(h.y)) < 1e-10
    assert abs(h.omega - 1.0) < 1e-10
    # Critical eigenvector: A q = i omega q at the Hopf point.
    a = jax.jacfwd(lambda y: hopf_cartesian(0.0, y, {**params, "mu": jnp.array(h.p)}))(h.y)
    np.testing.assert_allclose(np.asarray(a) @ h.eigenvector, 1j * h.omega * h.eigenvector,
                               atol=1e-10)
    # Kuznetsov's l1 with q^H q = 1 for w' = (mu + i) w + c w |w|^2 is 2 Re(c) / omega.
    assert abs(h.lyapunov - 2 * c_re) < 1e-9
    assert h.subcritical == (c_re > 0)
    # Stable before, unstable after, with a complex pair.
    assert np.all(br.stable[br.p < -1e-6]) and not np.any(br.stable[br.p > 1e-6])


def brusselator(t, y, params):
    x, v = y[0], y[1]
    a, b = params["a"], params["b"]
    return jnp.stack([a - (b + 1) * x + x * x * v, b * x - x * x * v])


def test_hopf_brusselator_off_origin():
    # Equilibrium (a, b/a); Hopf at b = 1 + a^2 with omega = a (Kuznetsov 2004, ex. 3.x).
    a = 1.5
    params = {"a": jnp.array(a), "b": jnp.array(2.0)}
    br = rj.continue_equilibria(
        brusselator, jnp.array([a, 2.0 / a]), params, lambda p: p["b"], p_span=(1.0, 4.0),
        ds=0.1, ds_max=0.3,
    )
    (h,) = br.hopf_points()
    assert abs(h.p - (1 + a * a)) < 1e-10
    assert abs(h.omega - a) < 1e-10
    np.testing.assert_allclose(h.y, [a, (1 + a * a) / a], atol=1e-10)
    assert h.lyapunov < 0  # the Brusselator's Hopf point is supercritical


def test_lyapunov_sign_invariant_under_linear_change_of_coordinates():
    t = jnp.array([[2.0, 0.7], [-0.3, 0.5]])
    t_inv = jnp.linalg.inv(t)

    def skewed(time, z, params):
        return t @ hopf_cartesian(time, t_inv @ z, params)

    for params, sign in ((subcritical_params(-0.5), 1), (supercritical_params(-0.5), -1)):
        br = rj.continue_equilibria(
            skewed, jnp.array([0.0, 0.0]), params, mu_lens, p_span=(-0.5, 0.5), ds=0.07,
            ds_max=0.1,
        )
        (h,) = br.hopf_points()
        assert abs(h.p) < 1e-10 and np.sign(h.lyapunov) == sign


@pytest.fixture
def located_kinds(monkeypatch):
    """The `events` of every call of the equilibria's compiled locator, in order."""
    import railjax.continuation._equilibria as eq_mod

    seen = []
    real = eq_mod._finalize_jit

    def spy(problem, alg, raw, max_special, events, lyapunov):
        seen.append(events)
        return real(problem, alg, raw, max_special, events, lyapunov)

    monkeypatch.setattr(eq_mod, "_finalize_jit", spy)
    return seen


def test_only_the_kinds_that_occur_are_located(located_kinds):
    # Above 20 states the locators compile second derivatives of the model (tens of seconds
    # on a vehicle): a branch with a Hopf point and no fold or branch point compiles no
    # fold or branch-point system, and a fold-only branch only the fold system. The points
    # are those of the full run. Small models keep all kinds (one program for every run).
    seen = located_kinds
    a = 1.5
    params = {"a": jnp.array(a), "b": jnp.array(2.0)}

    def padded_brusselator(t, y, p):
        return jnp.concatenate([brusselator(t, y[:2], p), -y[2:]])

    y0 = jnp.concatenate([jnp.array([a, 2.0 / a]), jnp.zeros(20)])
    br = rj.continue_equilibria(padded_brusselator, y0, params, lambda p: p["b"],
                                p_span=(1.0, 4.0), ds=0.1, ds_max=0.3, lyapunov=False,
                                hopf_locator="newton")
    (h,) = br.hopf_points()
    assert abs(h.p - (1 + a * a)) < 1e-10 and abs(h.omega - a) < 1e-10
    assert seen[-1] == ("hopf",)

    def saddle_node(t, y, p):  # y' = p - y^2: equilibria +-sqrt(p), a fold at p = 0
        return jnp.concatenate([jnp.stack([p["p"] - y[0] ** 2]), -y[1:]])

    for n in (1, 21):
        br = rj.continue_equilibria(saddle_node, jnp.zeros(n).at[0].set(-1.0),
                                    {"p": jnp.array(1.0)}, lambda p: p["p"], p_span=(-0.5, 2.0),
                                    ds=0.05, ds_max=0.1, direction=-1)
        folds = br.fold_points()
        assert len(folds) == 1 and abs(folds[0].p) < 1e-10 and abs(folds[0].y[0]) < 1e-5
        assert seen[-1] == (("fold", "hopf", "branch_point") if n == 1 else ("fold",))


def padded_hopf(t, y, params):
    """The subcritical normal form beside 20 decaying states (rates 1..20): 22 states."""
    return jnp.concatenate([hopf_cartesian(t, y[:2], params),
                            -jnp.arange(1.0, 21.0) * y[2:]])


def test_hopf_secant_on_a_large_model_matches_the_hopf_system(located_kinds):
    # Above 20 states "auto" locates Hopf points by the secant on the crossing pair's real
    # part (no second derivatives compiled): the exact Hopf point mu = 0, omega = 1 of the
    # padded normal form, as the Hopf system finds it, with its eigenvector.
    seen = located_kinds
    params = subcritical_params(-0.5)
    found = {}
    for locator in ("auto", "newton"):
        br = rj.continue_equilibria(padded_hopf, jnp.zeros(22), params, mu_lens,
                                    p_span=(-0.5, 0.5), ds=0.07, ds_max=0.1, lyapunov=False,
                                    hopf_locator=locator)
        (h,) = br.hopf_points()
        found[locator] = h
        assert h.converged and abs(h.p) < 1e-10 and abs(h.omega - 1.0) < 1e-10
        assert np.max(np.abs(h.y)) < 1e-10
        a = jax.jacfwd(lambda y: padded_hopf(0.0, y, {**params, "mu": jnp.array(h.p)}))(h.y)
        np.testing.assert_allclose(np.asarray(a) @ h.eigenvector, 1j * h.omega * h.eigenvector,
                                   atol=1e-9)
        assert abs(np.linalg.norm(h.eigenvector) - 1.0) < 1e-12
    assert "hopf" not in seen[0] and "hopf" in seen[1]
    assert abs(found["auto"].p - found["newton"].p) < 1e-10
    with pytest.raises(ValueError, match="hopf_locator"):
        rj.continue_equilibria(padded_hopf, jnp.zeros(22), params, mu_lens, p_span=(-0.5, 0.5),
                               hopf_locator="bisect")
