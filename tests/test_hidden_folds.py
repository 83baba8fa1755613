"""Folds of cycles that a continuation step passed unseen: a pair of folds within one step
(the tangent's parameter component has one sign at both ends), found by the step's cubic
Hermite interpolant and a walk through it, and located against their exact values."""

import types

import diffrax as dfx
import jax.numpy as jnp
import numpy as np
import pytest

import railjax as rj
from railjax.periodic._cycle_branch import _hidden_fold_pairs

# h'(rho) = (rho - 1)(rho - 1.3)(rho - 3), h(0) = 0.
ROOTS = (1.0, 1.3, 3.0)


def h(rho):
    a, b, c = ROOTS
    return (rho**4 / 4 - (a + b + c) * rho**3 / 3 + (a * b + b * c + c * a) * rho**2 / 2
            - a * b * c * rho)


def wiggle(t, y, params):
    """x' = g x - v, v' = g v + x with g = mu + shift - k h(x^2 + v^2).

    Its cycles are the circles rho = r^2 with mu = -shift + k h(rho), folds where
    h'(rho) = 0: for k > 0 the branch falls from the Hopf point (mu = -shift) to a fold at
    rho = 1, rises by 8.3e-4 k to one at rho = 1.3 (a narrow wiggle that a long step
    passes) and falls to the lowest at rho = 3; k < 0 mirrors it in mu about -shift."""
    x, v = y[0], y[1]
    g = params["mu"] + params["shift"] - params["k"] * h(x * x + v * v)
    return jnp.stack([g * x - v, g * v + x])


SHIFT = 0.1


def exact_fold(rho, k):
    return -SHIFT + k * h(rho)


def _branch(k, ds, locate):
    par = {name: jnp.asarray(v) for name, v in dict(mu=-0.5, shift=SHIFT, k=k).items()}
    eq = rj.continue_equilibria(wiggle, jnp.zeros(2), par, lambda q: q["mu"],
                                p_span=(-0.5, 0.5), ds=0.07, ds_max=0.1)
    (hopf,) = eq.hopf_points()
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)
    # Long steps of a fixed length (ds = ds_max) in the amplitude's own unit: the run
    # steps over the wiggle at rho = 1 ... 1.3 (checked below).
    return rj.continue_cycles(wiggle, hopf, par, lambda q: q["mu"], p_span=(-0.6, 0.3),
                              flow=flow, max_steps=40, ds=ds, ds_max=ds, u_scale=1.0,
                              p_scale=0.1, locate=locate)


def _fold_at(cb, rho):
    """The fold point nearest to radius^2 `rho`."""
    folds = cb.fold_points()
    return min(folds, key=lambda s: abs(float(np.sum(np.asarray(s.y0) ** 2)) - rho))


def _check(fold, rho, k):
    assert fold.converged and fold.result == rj.RESULTS.successful
    assert abs(fold.p - exact_fold(rho, k)) < 1e-8
    assert abs(np.sum(np.asarray(fold.y0) ** 2) - rho) < 1e-6
    assert abs(fold.period - 2 * np.pi) < 1e-6


def test_a_pair_of_folds_within_one_step_is_located():
    k = 0.1
    cb = _branch(k, 0.3, "all")
    assert len(cb.fold_points()) == 3
    first, second, lowest = (_fold_at(cb, r) for r in ROOTS)
    for fold, rho in zip((first, second, lowest), ROOTS):
        _check(fold, rho, k)
    # Both folds of the wiggle lie in one step: no branch point came between them.
    assert first.index == second.index
    rho = np.sum(np.asarray(cb.y0) ** 2, axis=1)
    i = first.index
    assert rho[i] < 1.0 and rho[i + 1] > 1.3


def test_the_lowest_fold_inside_a_hidden_pair_is_located():
    # Mirrored: the branch rises from the Hopf point to a fold at rho = 1, dips to the
    # lowest fold at rho = 1.3 within one step and rises to a fold at rho = 3.
    k = -0.1
    cb = _branch(k, 0.3, "lowest_fold")
    low = _fold_at(cb, 1.3)
    _check(low, 1.3, k)
    top = _fold_at(cb, 1.0)
    assert top.index == low.index
    assert top.result == rj.RESULTS.not_requested and not top.converged
    # Reported from the walk's bracket, not located.
    assert abs(top.p - exact_fold(1.0, k)) < 1e-4


def test_a_fold_located_from_its_bracket_is_the_bracketed_one():
    # ds = 0.2 puts a branch point inside the wiggle (rho = 1.25): the bracket of the fold
    # at rho = 1 ends next to the fold at 1.3, where Newton from its interpolated start
    # went (and reported the 1.3 fold twice). A located fold must turn the branch the way
    # its bracket does.
    k = 0.1
    cb = _branch(k, 0.2, "all")
    assert len(cb.fold_points()) == 3
    for rho in ROOTS:
        _check(_fold_at(cb, rho), rho, k)


def _raw(s_a, s_b, p_of, dp_of):
    """Two branch points of the curve (u, p) = (s, p_of(s)) with their unit tangents."""
    u = np.array([[s_a], [s_b]])
    p = np.array([p_of(s_a), p_of(s_b)])
    tau = np.array([[1.0, dp_of(s)] for s in (s_a, s_b)])
    tau /= np.linalg.norm(tau, axis=1, keepdims=True)
    return types.SimpleNamespace(u=u, p=p, tau=tau)


@pytest.mark.parametrize("s_end, certain", [(1.2, True), (1.8, False)])
def test_hidden_pair_detection(s_end, certain):
    # p = s^3 - 3 s turns at s = -1 (a maximum, p = 2) and s = 1 (a minimum, p = -2);
    # the tangent's p component is positive at s = +-1.2 and +-1.8. Between +-1.2, p
    # falls (against both tangents: a certain pair); between +-1.8 it rises (suspected).
    alg = rj.PALC(u_scale=1.0, p_scale=1.0)
    raw = _raw(-s_end, s_end, lambda s: s**3 - 3 * s, lambda s: 3 * s**2 - 3)
    found = _hidden_fold_pairs(raw, alg, 2)
    assert set(found) == {0}
    roots, (z_max, z_min), chord, is_certain = found[0]
    assert is_certain is certain
    assert 0 < roots[0] < roots[1] < chord
    if certain:  # the turns lie beyond both ends in p
        assert z_max[-1] > raw.p[0] and z_min[-1] < raw.p[1]
    assert z_max[-1] > z_min[-1]
    assert -1.5 < z_max[0] < -0.5 and 0.5 < z_min[0] < 1.5
    # A monotone curve has no pair.
    mono = _raw(-s_end, s_end, lambda s: s**3 + s, lambda s: 3 * s**2 + 1)
    assert _hidden_fold_pairs(mono, alg, 2) == {}
